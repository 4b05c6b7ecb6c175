"""`python -m services.arm_controller --config deploy/config/arm_controller.toml [--set section.field=value]`."""

import sys

from common.runtime import main_for
from services.arm_controller.node import ArmController

sys.exit(main_for(ArmController))
