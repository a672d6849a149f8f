import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

DC_MOTOR = os.path.join(ROOT, "tests", "plants", "dc_motor.py")
MAGLEV = os.path.join(ROOT, "tests", "plants", "maglev.py")
CARTPOLE = os.path.join(ROOT, "tests", "plants", "cartpole.py")
SERVO = os.path.join(ROOT, "tests", "plants", "servo2.py")
THERMAL = os.path.join(ROOT, "tests", "plants", "thermal2.py")

from hypothesis import settings  # noqa: E402

# Every run of the suite (make test, CI) draws the same examples: a property test must not
# find a new input in a landing's CI run. HYPOTHESIS_PROFILE=explore searches afresh (and
# longer); fix what it finds and keep the input as an explicit example.
settings.register_profile("ci", derandomize=True, print_blob=True, database=None)
settings.register_profile("explore", max_examples=500)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


import pytest  # noqa: E402


@pytest.fixture(scope="module")
def cone():
    """The QP problem of the default amb_cone design (certify.instances.reference_problem)."""
    from ofmpc_gen.certify.instances import reference_problem
    return reference_problem("amb_cone")


@pytest.fixture(scope="module")
def onedof():
    """The QP problem of the default amb_1dof design."""
    from ofmpc_gen.certify.instances import reference_problem
    return reference_problem("amb_1dof")
