import sys

from common.runtime import main_for
from services.router import Router

sys.exit(main_for(Router))
