"""The driver against vsm_sim's simulated rig (in-process on python-can's virtual bus, or as its own
process behind the remote bridge): these tests need vsm_sim, so they live here, not in vsm_control's
package tests (vsm_control must not depend on vsm_sim). `support` is tests/support."""
import sys
from pathlib import Path

TESTS = str(Path(__file__).resolve().parents[1])
if TESTS not in sys.path:
    sys.path.insert(0, TESTS)
