import sys

from common.runtime import main_for
from services.recorder.node import Recorder

sys.exit(main_for(Recorder))
