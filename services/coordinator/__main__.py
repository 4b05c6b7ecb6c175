import sys

from common.runtime import main_for
from services.coordinator.node import Coordinator

sys.exit(main_for(Coordinator))
