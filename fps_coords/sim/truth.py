"""Weather and simulated truth of a night: temperature against time, and the true focal-plane ->
wok scale the guide cameras see (a thermal model), as plain functions of Unix nanoseconds.

The truth is tabulated once per night on a regular grid (``step_s``, default 60 s) and
interpolated linearly: the same table is handed to the camera node (parameters ``truth_time_s``
/ ``truth_scale``) and used by the summary, so both see exactly the same truth.
"""

import math

import numpy as np

NS = 1_000_000_000


class WeatherModel:
    """Outside temperature (C) over the night; humidity and pressure are held fixed.

    ``temperature`` is a number (fixed) or a mapping ``{start, end, tau_h}``: the temperature falls
    from ``start`` (at ``t0_ns``, dusk) towards ``end`` exponentially with e-folding time ``tau_h``
    hours (``tau_h`` null or 0: linearly, reaching ``end`` at ``t1_ns``, dawn).
    """

    def __init__(self, t0_ns, t1_ns, temperature=10.0, humidity=0.5, pressure=None):
        self.t0_ns, self.t1_ns = int(t0_ns), int(t1_ns)
        if isinstance(temperature, dict):
            self.start = float(temperature["start"])
            self.end = float(temperature.get("end", self.start))
            tau = temperature.get("tau_h")
            self.tau_h = float(tau) if tau else 0.0
        else:
            self.start = self.end = float(temperature)
            self.tau_h = 0.0
        self.humidity = float(humidity)
        self.pressure = None if pressure is None else float(pressure)

    def temperature(self, t_ns):
        h = (np.asarray(t_ns, float) - self.t0_ns) / (3600.0 * NS)
        if self.tau_h > 0:
            return self.end + (self.start - self.end) * np.exp(-np.maximum(h, 0.0) / self.tau_h)
        span_h = max((self.t1_ns - self.t0_ns) / (3600.0 * NS), 1e-9)
        return self.start + (self.end - self.start) * np.clip(h / span_h, 0.0, 1.0)


class TruthModel:
    """The true scale (what the cameras see) against time:

    ``scale(t) = base * (1 + 1e-6 * (initial_error_ppm + ppm_per_c * (T(t) - T(t0))
    + drift_ppm_per_hour * hours since t0))``

    with ``base`` the site's default scale (the guider's starting value), so the guider starts
    ``initial_error_ppm`` off. Also carries the true rotation (deg), offset (mm) and centroid
    noise (pix) and the noise seed, which are constant over the night.
    """

    def __init__(self, base_scale, weather, *, initial_error_ppm=300.0, ppm_per_c=0.0, drift_ppm_per_hour=0.0,
                 rotation_deg=0.0, offset_mm=(0.0, 0.0), centroid_noise_pix=0.05, seed=0, step_s=60.0):
        self.base = float(base_scale)
        self.weather = weather
        self.initial_error_ppm = float(initial_error_ppm)
        self.ppm_per_c = float(ppm_per_c)
        self.drift_ppm_per_hour = float(drift_ppm_per_hour)
        self.rotation_deg = float(rotation_deg)
        self.offset_mm = (float(offset_mm[0]), float(offset_mm[1]))
        self.centroid_noise_pix = float(centroid_noise_pix)
        self.seed = int(seed)
        t0, t1 = weather.t0_ns, weather.t1_ns
        # whole night plus an hour either side (warm-up before dusk, a field running past dawn)
        n = int(math.ceil((t1 - t0 + 2 * 3600 * NS) / (step_s * NS))) + 1
        self.table_s = (t0 - 3600 * NS) / NS + step_s * np.arange(n)
        self.table_scale = self._exact(self.table_s * NS)

    def _exact(self, t_ns):
        t_ns = np.asarray(t_ns, float)
        w = self.weather
        ppm = (self.initial_error_ppm + self.ppm_per_c * (w.temperature(t_ns) - w.temperature(w.t0_ns))
               + self.drift_ppm_per_hour * (t_ns - w.t0_ns) / (3600.0 * NS))
        return self.base * (1.0 + 1e-6 * ppm)

    def scale(self, t_ns):
        """True scale at ``t_ns`` (Unix ns, scalar or array): the tabulated model, interpolated."""
        return np.interp(np.asarray(t_ns, float) / NS, self.table_s, self.table_scale)

    def camera_parameters(self):
        """Parameters of the camera node that make it see this truth."""
        return dict(truth_time_s=[float(v) for v in self.table_s], truth_scale=[float(v) for v in self.table_scale],
                    rotation=self.rotation_deg, offset_x=self.offset_mm[0], offset_y=self.offset_mm[1],
                    noise_pix=self.centroid_noise_pix, seed=self.seed)
