import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

DC_MOTOR = os.path.join(ROOT, "tests", "plants", "dc_motor.py")

from hypothesis import settings  # noqa: E402

# CI runs are reproducible; locally, hypothesis explores new examples every run.
settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("explore", max_examples=500)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci" if os.environ.get("CI") else "default"))
