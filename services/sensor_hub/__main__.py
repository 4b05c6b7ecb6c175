import sys

from common.runtime import main_for
from services.sensor_hub.node import SensorHub

sys.exit(main_for(SensorHub))
