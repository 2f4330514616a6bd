"""Night simulation: plans (:mod:`.plan`), weather and truth models (:mod:`.truth`), the summary
(:mod:`.summary`) -- plain numpy, no ROS -- and the rclpy night driver (:mod:`.driver`).
``launch_scripts/night.py`` (``fps-night``) ties them to the node suite and the recorder."""

from .plan import FieldPlan, Plan, PlanError, Slot, load_plan
from .summary import NightSummary, converged_after, format_summary
from .truth import TruthModel, WeatherModel

__all__ = ["FieldPlan", "NightSummary", "Plan", "PlanError", "Slot", "TruthModel", "WeatherModel", "converged_after",
           "format_summary", "load_plan"]
