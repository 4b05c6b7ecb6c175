"""Access control at the lab-local router (deploy/lab-local/router.json5), subjects by certificate CN."""

from __future__ import annotations

import pytest

from common import keys
from tests.integration.harness import wait_until
from tests.security.lab import TlsRouter, put_until

ENC = "application/octet-stream"


MARKERS = 10  # rounds of puts seen arriving on the open key before a key's silence counts as a denial


def _delivered(router: TlsRouter, publisher_role: str, key: str, receiver_role: str = "coordinator-host") -> bool:
    """Whether `publisher_role`'s put on `key` reaches a subscriber holding `receiver_role`'s certificate. The put
    is repeated with a marker on an open key after it: `key` arriving ends it; otherwise MARKERS markers must
    arrive first. One marker is not enough: the two subscriptions reach the publisher separately, and a put before
    its key's subscription got there was dropped at the publisher while the marker behind it went through (seen
    once in CI)."""
    marker = keys.health(router.site, "acl-marker")  # health/** is open to every identity
    seen: dict[str, list[bytes]] = {key: [], marker: []}
    with router.client(receiver_role) as rx, router.client(publisher_role) as tx:
        for k in seen:
            rx.subscribe(k, None, lambda raw: seen[raw.key].append(raw.payload))

        def put() -> None:
            tx.publish_raw(key, ENC, publisher_role.encode())
            tx.publish_raw(marker, ENC, b"marker")

        arrived = put_until(put, lambda: bool(seen[key]) or len(seen[marker]) >= MARKERS, timeout_s=10.0)
        assert arrived, f"the marker on an open key arrived {len(seen[marker])} times, not {MARKERS}"
    return bool(seen[key])


def test_the_sensor_hub_identity_publishes_raw_samples(tls_router: TlsRouter):
    assert _delivered(tls_router, "operator-station", keys.ppg(tls_router.site, "left"))


def test_raw_samples_from_the_estimator_box_are_denied_and_logged(tls_router: TlsRouter):
    key = keys.ppg(tls_router.site, "left")
    assert not _delivered(tls_router, "estimator-box", key)
    wait_until(lambda: "unauthorized to Put" in tls_router.log_text(), 5, "the router's ACL denial log")
    assert "CertCommonName(estimator-box)" in tls_router.log_text()


@pytest.mark.parametrize("role", ["coordinator-host", "robot-host"])
def test_coordinator_and_arm_controller_publish_assist_requests(tls_router: TlsRouter, role: str):
    assert _delivered(tls_router, role, keys.assist_request(tls_router.site, "left"))


@pytest.mark.parametrize(
    ("role", "key_of"),
    [
        ("estimator-box", lambda s: keys.assist_request(s, "left")),
        ("operator-station", lambda s: keys.joint_command(s, "left", "slave")),
        ("perception-box", lambda s: keys.control_mode(s, "left")),
        ("recorder", lambda s: keys.joint_command(s, "left", "slave")),
    ],
)
def test_other_identities_cannot_command_the_arms(tls_router: TlsRouter, role: str, key_of):
    assert not _delivered(tls_router, role, key_of(tls_router.site))


@pytest.mark.parametrize(
    ("role", "key_of", "delivered"),
    [
        # an affect estimate with a high p_adverse starts an assist: only the estimator box may publish one
        ("estimator-box", lambda s: keys.affect(s, "P01"), True),
        ("operator-station", lambda s: keys.affect(s, "P01"), False),
        ("robot-host", lambda s: keys.physio_features(s, "P01"), False),
        # arm states feed the coordinator's policies: only the arm controller's host
        ("robot-host", lambda s: keys.arm_state(s, "left", "slave"), True),
        ("coordinator-host", lambda s: keys.arm_state(s, "left", "slave"), False),
        # an episode event ends an assist: the coordinator and the arm controller only
        ("coordinator-host", lambda s: keys.assist_episode(s, "left"), True),
        ("estimator-box", lambda s: keys.assist_episode(s, "left"), False),
        # an object target steers an approach: the perception box only
        ("perception-box", lambda s: keys.object_target(s, "red_block", "left"), True),
        ("estimator-box", lambda s: keys.object_target(s, "red_block", "left"), False),
        ("coordinator-host", lambda s: keys.operator_display(s), True),
        ("estimator-box", lambda s: keys.operator_display(s), False),
        ("coordinator-host", lambda s: keys.task_events(s), True),
        ("perception-box", lambda s: keys.task_events(s), False),
        ("robot-host", lambda s: keys.task_events(s), False),  # a task error would abort an assist
        ("sim", lambda s: keys.task_events(s), True),  # the lab-local simulator's operator
        ("sim", lambda s: keys.sim_arm_joints(s, "left", "slave"), True),
        ("robot-host", lambda s: keys.sim_arm_target(s, "left", "slave"), True),  # the arm controller's sim backend
        ("operator-station", lambda s: keys.sim_arm_target(s, "left", "slave"), False),
        ("sim", lambda s: keys.joint_command(s, "left", "slave"), False),
        ("operator-station", lambda s: keys.sensor_status(s, "polar-left"), True),
        ("estimator-box", lambda s: keys.sensor_status(s, "polar-left"), False),
        ("operator-station", lambda s: keys.rgbd(s, "overhead"), False),
        # a service's health report comes only from the host role that runs it
        ("coordinator-host", lambda s: keys.health(s, "coordinator"), True),
        ("recorder", lambda s: keys.health(s, "coordinator"), False),
        ("estimator-box", lambda s: keys.health(s, "arm_controller"), False),
    ],
)
def test_each_key_space_takes_puts_only_from_the_roles_that_publish_it(tls_router, role, key_of, delivered):
    assert _delivered(tls_router, role, key_of(tls_router.site)) is delivered


@pytest.mark.parametrize(
    ("publisher", "key_of", "receiver", "delivered"),
    [
        # the health data (PPG, face video, affect) reaches only the roles that process or show it
        ("operator-station", lambda s: keys.ppg(s, "left"), "estimator-box", True),
        ("operator-station", lambda s: keys.ppg(s, "left"), "recorder", True),
        ("operator-station", lambda s: keys.face_frame(s), "robot-host", False),
        ("operator-station", lambda s: keys.ppg(s, "left"), "perception-box", False),
        ("estimator-box", lambda s: keys.affect(s, "P01"), "coordinator-host", True),
        ("estimator-box", lambda s: keys.affect(s, "P01"), "operator-station", True),  # the dashboard
        ("estimator-box", lambda s: keys.affect(s, "P01"), "robot-host", False),
        ("estimator-box", lambda s: keys.physio_features(s, "P01"), "sim", False),
        ("perception-box", lambda s: keys.rgbd(s, "overhead"), "robot-host", True),  # not health data
    ],
)
def test_health_data_reaches_only_the_roles_that_use_it(tls_router, publisher, key_of, receiver, delivered):
    assert _delivered(tls_router, publisher, key_of(tls_router.site), receiver) is delivered


def _token_seen(router: TlsRouter, role: str, key: str) -> bool:
    """Whether `role`'s liveliness token on `key` reaches a watcher; a token on an open key from the same session
    must be seen first, so a missing one is a denial, not a slow declaration."""
    import time

    marker = keys.liveliness(router.site, "acl-marker")
    with router.client("coordinator-host") as rx, router.client(role) as tx:
        tx.liveliness_token(marker)
        tx.liveliness_token(key)
        deadline = time.monotonic() + 10.0
        while not rx.alive(marker, timeout_s=0.5):
            assert time.monotonic() < deadline, f"the token on the open key {marker} never arrived"
        time.sleep(0.3)
        return bool(rx.alive(key, timeout_s=0.5))


@pytest.mark.parametrize(("role", "seen"), [("coordinator-host", True), ("estimator-box", False), ("recorder", False)])
def test_only_the_coordinator_host_declares_the_coordinators_liveliness(tls_router: TlsRouter, role: str, seen: bool):
    # the arm controller aborts an assist when the coordinator's token goes: a spoofed one would hide its death
    assert _token_seen(tls_router, role, keys.liveliness(tls_router.site, "coordinator")) is seen


def test_perception_publishes_only_its_rgbd_frames_under_raw(tls_router: TlsRouter):
    site = tls_router.site
    assert _delivered(tls_router, "perception-box", keys.rgbd(site, "overhead"))
    assert not _delivered(tls_router, "perception-box", keys.radar(site))


def test_the_recorder_publishes_nothing_but_its_health(tls_router: TlsRouter):
    site = tls_router.site
    assert not _delivered(tls_router, "recorder", keys.ppg(site, "left"))
    assert not _delivered(tls_router, "recorder", keys.affect(site, "P01"))
    assert _delivered(tls_router, "recorder", keys.health(site, "recorder"))


@pytest.mark.parametrize(("role", "delivered"), [("operator-station", True), ("coordinator-host", True),
                                                 ("estimator-box", False), ("perception-box", False)])  # fmt: skip
def test_only_the_operator_station_and_the_experimenter_stop_or_release_the_arms(tls_router, role, delivered):
    assert _delivered(tls_router, role, keys.operator_stop(tls_router.site)) is delivered


@pytest.mark.parametrize(("role", "answered"), [("perception-box", True), ("estimator-box", False)])
def test_only_the_perception_box_answers_target_queries(tls_router, role, answered):
    import time

    from common.messages import TargetQuery, TargetReply

    site = tls_router.site
    key = keys.target_query(site, "red_block", "left")

    def answer(_k, q):
        return TargetReply(t_ns=1, object_name=q.object_name, pair=q.pair, ok=True, p_base=[0.3, 0.0, 0.02])

    with tls_router.client(role) as box, tls_router.client("coordinator-host") as coordinator:
        box.queryable(key, TargetQuery, answer)
        replies: list = []
        deadline = time.monotonic() + (10.0 if answered else 3.0)
        while not replies and time.monotonic() < deadline:  # until the queryable's declaration has propagated
            replies = coordinator.query(key, TargetQuery(t_ns=1, object_name="red_block", pair="left"),
                                        TargetReply, timeout_s=0.5)  # fmt: skip
        assert bool(replies) is answered
