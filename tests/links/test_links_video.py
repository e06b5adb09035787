"""The video links: damaged H.264 pictures are dropped, never used; the framed channel keeps capture times."""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest

from gapflyt.hil.video import H264Encoder, datagrams
from gapflyt.links.video import (
    KEY_FRAME_REQUEST,
    FramedH264Receiver,
    H264Decoder,
    frame_datagrams,
    parse_frame_datagram,
)

WIDTH, HEIGHT = 96, 64


def _images(n: int, seed: int = 0) -> list[np.ndarray]:
    """A textured picture panning one pixel a frame (P-frames that depend on their predecessors)."""
    rng = np.random.default_rng(seed)
    # Grey blocks of 4 pixels: coarse enough for the 4:2:0 chroma and the encoder's quantisation.
    blocks = rng.integers(0, 256, (HEIGHT // 4, (WIDTH + n) // 4 + 1), dtype=np.uint8)
    wide = np.repeat(np.kron(blocks, np.ones((4, 4), np.uint8))[..., None], 3, axis=2)
    return [np.ascontiguousarray(wide[:, i:i + WIDTH]) for i in range(n)]


def _error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a.astype(int) - b.astype(int)).mean())


def test_frame_datagrams_round_trip_and_refuse_foreign_data():
    data = bytes(range(256)) * 20
    pieces = frame_datagrams(data, 7, True, 12.345678, size=600, copies=1)
    assert all(len(p) <= 600 for p in pieces)
    assert frame_datagrams(data, 7, True, 12.345678, size=600, copies=2) == pieces + pieces
    parsed = [parse_frame_datagram(p) for p in pieces]
    assert {p[0] for p in parsed} == {7} and [p[1] for p in parsed] == list(range(len(pieces)))
    assert all(p[2] == len(pieces) and p[3] for p in parsed)
    assert parsed[0][4] == pytest.approx(12.345678, abs=1e-6)
    assert b"".join(p[5] for p in parsed) == data
    assert parse_frame_datagram(b"\x00\x00\x00\x01\x67" + b"x" * 40) is None  # raw H.264 is not framed
    assert parse_frame_datagram(b"GFV1") is None


@pytest.mark.slow
def test_raw_stream_decoder_drops_pictures_from_a_loss_to_the_next_key_frame():
    images = _images(24)
    encoder, decoder = H264Encoder(WIDTH, HEIGHT, 30.0, key_frame_interval=10), H264Decoder()
    delivered = []
    for i, image in enumerate(images):
        pieces = datagrams(encoder.encode(image), size=200)
        if i == 10:
            assert len(pieces) > 3
            pieces = pieces[:2] + pieces[3:]  # a datagram of the key frame at 10 is lost
        delivered.append([frame for piece in pieces for frame in decoder.feed(piece)])
    # Frames before the loss and from the next key frame (20) on come through intact; none in between.
    for i in (*range(10), *range(20, 24)):
        assert len(delivered[i]) == 1 and _error(delivered[i][0], images[i]) < 4.0, i
    assert all(not delivered[i] for i in range(10, 20))
    assert decoder.damaged == 10


@pytest.mark.slow
@pytest.mark.parametrize("kept", [slice(1, None), slice(0, 0)], ids=["first datagram lost", "whole frame lost"])
def test_raw_stream_decoder_drops_pictures_after_a_silently_lost_one(kept):
    """A P-frame without its first datagram, or lost whole, leaves no decoder error: the next pictures decode against
    the wrong reference, and only the frame_num gap shows it. They are dropped to the next key frame all the same."""
    images = _images(24, seed=1)
    encoder, decoder = H264Encoder(WIDTH, HEIGHT, 30.0, key_frame_interval=10), H264Decoder()
    delivered = []
    for i, image in enumerate(images):
        pieces = datagrams(encoder.encode(image), size=60)
        if i == 5:
            assert len(pieces) > 1
            pieces = pieces[kept]
        delivered.append([frame for piece in pieces for frame in decoder.feed(piece)])
    for i in (*range(5), *range(10, 24)):
        assert len(delivered[i]) == 1 and _error(delivered[i][0], images[i]) < 4.0, i
    assert all(not delivered[i] for i in range(5, 10))


def _send_stream(sender: socket.socket, port: int, images, lose: set, requests: list, stop: threading.Event):
    encoder = H264Encoder(WIDTH, HEIGHT, 30.0, key_frame_interval=1000)
    sender.settimeout(0.005)
    for i, image in enumerate(images):
        try:
            while True:
                data, _ = sender.recvfrom(100)
                if data == KEY_FRAME_REQUEST:
                    requests.append(i)
                    encoder.request_key_frame()
        except (TimeoutError, socket.timeout):
            pass
        data = encoder.encode(image)
        for k, piece in enumerate(frame_datagrams(data, i, encoder.last_was_key, 100.0 + i / 30.0, size=300)):
            if (i, k) not in lose:
                sender.sendto(piece, ("127.0.0.1", port))
        time.sleep(0.02)
    stop.set()


@pytest.mark.slow
def test_framed_receiver_drops_damage_asks_for_a_key_frame_and_keeps_capture_times():
    images = _images(30, seed=1)
    got: list[tuple[np.ndarray, float]] = []
    receiver = FramedH264Receiver("127.0.0.1", 0, lambda image, t: got.append((image, t))).start()
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sender.bind(("127.0.0.1", 0))
    requests: list[int] = []
    stop = threading.Event()
    try:
        # Both copies of frame 8's one datagram are lost; one of the two copies of frame 20's first piece is.
        _send_stream(sender, receiver.port, images, {(8, 0), (8, 1), (20, 0)}, requests, stop)
        time.sleep(0.2)
    finally:
        receiver.close()
        sender.close()
    index = {round((t - 100.0) * 30.0): image for image, t in got}
    # Frame 8 is lost: it and the P-frames after it are dropped until the key frame the receiver asked for;
    # frame 20 comes through on the copy.
    assert requests and 9 <= requests[0] <= 12
    assert 8 not in index and all(i in index for i in range(8))
    assert all(i in index for i in range(requests[0], 30))
    assert receiver.key_requests >= 1 and receiver.frames_dropped == len(set(range(30)) - set(index))
    for i, image in index.items():  # every frame delivered is sound, and carries its own capture time
        assert _error(image, images[i]) < 4.0, i


def test_reception_puts_vehicle_stamps_on_the_local_clock_and_wakes_a_waiter():
    from gapflyt.links.messages import StateEstimate
    from gapflyt.links.reception import Reception

    reception = Reception()
    assert reception.wait_frame(-1, 0.01) is None
    # Estimates stamped 5.00, 5.01, ... on the vehicle's clock arrive 0.04 s (link) later on a clock offset by 100 s.
    for i in range(40):
        t = 5.0 + 0.01 * i
        reception.add_estimate(StateEstimate(received_s=100.0 + t + 0.04 + (0.002 if i % 7 == 0 else 0.0),
                                             position=np.zeros(3), velocity=np.zeros(3), rotation=np.eye(3),
                                             vehicle_time_s=t))
    # A stamp maps onto the arrival of the estimate stamped so: interpolated between two, extrapolated beyond.
    assert reception.local_time(5.2) == pytest.approx(105.24, abs=1e-9)
    assert reception.local_time(5.205) == pytest.approx(105.246, abs=1e-9)  # the one at 5.21 came 2 ms late
    assert reception.local_time(6.0) == pytest.approx(106.04, abs=1e-9)
    assert reception.newest_stamp_s() == pytest.approx(5.39)
    assert [e.vehicle_time_s for e in reception.estimates_since(105.4)] == pytest.approx([5.37, 5.38, 5.39])
    threading.Timer(0.05, reception.add_frame, (np.zeros((2, 2, 3), np.uint8), 1.5), {"stamp_s": 5.1}).start()
    frame = reception.wait_frame(-1, 2.0)
    assert frame is not None and frame.index == 0 and frame.time_s == 1.5 and reception.stamp(0) == 5.1
    assert reception.wait_frame(0, 0.01) is None
