"""Certificates once per test session (a lab CA and a second, foreign CA) and a TLS router per test."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.security.lab import TlsRouter, make_certs, start_tls_router


@pytest.fixture(scope="session")
def certs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_certs(tmp_path_factory.mktemp("lab-certs"))


@pytest.fixture(scope="session")
def foreign_certs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Same role names and CNs, signed by another CA: what an attacker with its own CA presents."""
    return make_certs(tmp_path_factory.mktemp("foreign-certs"))


@pytest.fixture
def tls_router(certs: Path, tmp_path: Path) -> Iterator[TlsRouter]:
    router = start_tls_router(certs, tmp_path / "router.log", f"sec{os.getpid()}")
    yield router
    router.stop()
