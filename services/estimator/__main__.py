import sys

from common.runtime import main_for
from services.estimator.node import Estimator

sys.exit(main_for(Estimator))
