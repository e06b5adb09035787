"""Hardware in the loop over loopback: the vehicle's side of each link, in its own process.

``peer_base``     what every peer does: flight modes, state and video streams, records, control
``tello_peer``    the loopback Tello (SDK 2.0 text protocol)
``mavlink_peer``  the loopback PX4 / ArduPilot (MAVLink 2, pymavlink's message classes)
``hooks``         ``dynamics_step(command, dt) -> state`` and ``render(state) -> image``: where the
                  rotorpy model and the renderer plug in
``video``         H.264 encoding of the peer's frames into datagrams
``peer_process``  a peer in a spawned process: start, control, records, stop

The peers may use the simulator (:mod:`gapflyt.sim`) and the links'
protocol modules (:mod:`gapflyt.links`); nothing onboard imports them.
"""
