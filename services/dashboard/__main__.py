import sys

from common.runtime import main_for
from services.dashboard.node import Dashboard

sys.exit(main_for(Dashboard))
