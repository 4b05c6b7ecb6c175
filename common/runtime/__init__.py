"""The service runtime used by every ASA service (DESIGN.md §3.1: functional core, thin shell)."""

from common.runtime.batch import BatchContext
from common.runtime.live import LiveContext
from common.runtime.runner import BatchService, add_service_arguments, main_for, run_live, start_batch
from common.runtime.service import Service, ServiceContext

__all__ = [
    "BatchContext",
    "BatchService",
    "LiveContext",
    "Service",
    "ServiceContext",
    "add_service_arguments",
    "main_for",
    "run_live",
    "start_batch",
]
