"""`asa bench sim` reports its figures and what it simulated (no timing is asserted)."""

import cv2

from sim.bench_session import run_benchmark


def test_sample_of_the_session_reports_every_stream_and_the_rate():
    before = cv2.getNumThreads()
    figures = run_benchmark(simulated_s=2.0)
    # on one core: OpenCV single-threaded while it runs, and the caller's setting back after it
    assert figures["opencv_threads"] == 1 and cv2.getNumThreads() == before
    assert figures["simulated_s"] == 2.0
    assert figures["completed"] is False  # a 2 s sample ends before the session does
    msgs = figures["messages"]
    # 4 arms at 100 Hz, face 10 Hz, RGB-D 15 Hz: 15 frames a second though 100 Hz steps do not divide its period
    assert msgs["ArmState"] == 4 * 200
    assert msgs["FaceFrame"] == 20
    assert msgs["RgbdFrame"] == 30
    assert msgs["BleNotification"] > 0 and msgs["SerialBytes"] > 0
    assert figures["realtime_factor"] > 0.0 and figures["peak_rss_bytes"] > 10_000_000
    # the cameras' own cost per simulated second: 15 RGB-D frames and 10 face frames, and the factor it bounds
    camera_ms = 15 * figures["rgbd_frame_ms"] + 10 * figures["face_frame_ms"]
    assert figures["rgbd_frame_ms"] > 0.0 and figures["face_frame_ms"] > 0.0
    assert abs(figures["camera_ms_per_simulated_s"] - camera_ms) < 0.02
    assert abs(figures["camera_bound_realtime_factor"] - 1e3 / figures["camera_ms_per_simulated_s"]) < 0.2
    # the same span again with every stream off: the world, the operator and the rules alone
    assert figures["world_simulated_s"] == 2.0
    assert figures["world_ms_per_simulated_s"] > 0.0
    assert abs(figures["world_bound_realtime_factor"] - 1e3 / figures["world_ms_per_simulated_s"]) < 0.2
    total_ms = figures["ms_per_simulated_s"]
    assert abs(total_ms - 1e3 * figures["wall_s"] / figures["simulated_s"]) < 3.0  # wall_s is rounded to 10 ms
    assert abs(figures["streams_ms_per_simulated_s"] - (total_ms - figures["world_ms_per_simulated_s"])) < 0.02
