"""Serve franka-sim on 127.0.0.1 only (its own command line binds every interface).

Run with franka-sim's own interpreter (it pins an older MuJoCo and NumPy than hqp's, so it
lives in a virtual environment of its own): ``python serve.py MJCF URDF [PROTOCOL]``. The MJCF
is the simulated arm (``$FR3_MJCF``), the URDF the model it sends to libfranka, PROTOCOL the
FCI version it speaks (10, the default; 5: a Panda's older firmware). SIGTERM stops it cleanly.
Nothing here imports hqp.
"""

import os
import signal
import sys


def main() -> None:
    mjcf, urdf = sys.argv[1], sys.argv[2]
    protocol = int(sys.argv[3]) if len(sys.argv) > 3 else 10
    os.environ["FR3_MJCF"] = mjcf  # (read when the simulator builds its model: set it first)
    from franka_sim import FrankaSimServer

    def stop(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)
    server = FrankaSimServer(
        host="127.0.0.1", urdf_path=urdf, enable_gripper=False, protocol_version=protocol
    )
    if protocol != 10:  # (a robot of another version answers libfranka's connect so)
        _refuse_other_versions(server, protocol)
    try:
        server.start()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()


def _refuse_other_versions(server, protocol: int) -> None:
    """Answer every connect as a robot of FCI version ``protocol`` answers a library of
    another: kIncompatibleLibraryVersion with its own version (franka-sim always accepts)."""
    from franka_sim.franka_protocol import ConnectStatus

    send = server.send_response

    def send_response(client_socket, command, command_id, status, version):
        if status == ConnectStatus.kSuccess and version == server.library_version:
            status, version = ConnectStatus.kIncompatibleLibraryVersion, protocol
        return send(
            client_socket, command=command, command_id=command_id, status=status, version=version
        )

    server.send_response = send_response


if __name__ == "__main__":
    main()
