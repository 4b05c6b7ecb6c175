import sys

from common.runtime import main_for
from services.perception.node import Perception

sys.exit(main_for(Perception))
