"""Serve franka-sim on 127.0.0.1 only (its own command line binds every interface).

Run with franka-sim's own interpreter (it pins an older MuJoCo and NumPy than hqp's, so it
lives in a virtual environment of its own): ``python serve.py MJCF URDF``. The MJCF is the
simulated arm (``$FR3_MJCF``), the URDF the model it sends to libfranka. SIGTERM stops it
cleanly. Nothing here imports hqp.
"""

import os
import signal
import sys


def main() -> None:
    mjcf, urdf = sys.argv[1], sys.argv[2]
    os.environ["FR3_MJCF"] = mjcf  # (read when the simulator builds its model: set it first)
    from franka_sim import FrankaSimServer

    def stop(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)
    server = FrankaSimServer(host="127.0.0.1", urdf_path=urdf, enable_gripper=False)
    try:
        server.start()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()


if __name__ == "__main__":
    main()
