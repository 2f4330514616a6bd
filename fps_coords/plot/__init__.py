"""Pictures of the FPS: the wok to scale, a night's time series, a static HTML night report.

Modules (matplotlib is imported lazily, only by the drawing modules, always with the Agg backend;
nothing here imports rclpy except the log readers, which need it to decode CDR messages):

* :mod:`~fps_coords.plot.scene`  what to draw, as numpy arrays in wok mm (no matplotlib): robots
  (alpha axis, beta axis, fibre, patrol annulus), targets and their flags, GFA chip outlines,
  guide stars, fiducials. Built from a design file and a time (the node logic, no log) or from
  the messages of a log. Also the geometry of the live markers node.
* :mod:`~fps_coords.plot.wok`    ``draw_wok(scene)``: the wok figure (PNG / SVG).
* :mod:`~fps_coords.plot.night`  ``night_series(log)`` / ``draw_night(series)``: altitude,
  parallactic angle, guider scale vs applied (and truth), placement error, reachable targets.
* :mod:`~fps_coords.plot.move`   ``read_moves(log)`` / ``draw_move`` / ``write_gif``: a robot move (unfold,
  FVC correction, fold) as planned and as executed (the joint states).
* :mod:`~fps_coords.plot.fvc`    ``read_fvc(log, field)`` / ``draw_fvc``: quiver of each FVC image's residuals.
* :mod:`~fps_coords.plot.report` ``write_report(log, html)``: one self-contained HTML page.
* :mod:`~fps_coords.plot.logdata` reading MCAP logs (``fps_coords.log.reader.LogReader``).
* :mod:`~fps_coords.plot.cli`    ``fps-plot wok|night|move|fvc|report`` and ``fps-report`` (``python -m fps_coords.plot``).
"""
