"""What CinePilot's pymavlink peers share: a MAVLink 2 endpoint that packs frames for a given
system and component, signed when given a key, without a file of its own (frames are sent by
hand, so a test controls which socket, and so which address, each one comes from)."""
import os
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

# 2015-01-01T00:00:00Z, the epoch of signing timestamps (10 us units).
SIGNING_EPOCH = 1420070400


class Sink:
    """A file-like that keeps nothing."""

    def write(self, _buf):
        pass


def endpoint(sys_id, comp_id, key=None):
    """A pymavlink encoder for (sys_id, comp_id); signs with `key` (32 bytes) when given."""
    m = mavlink2.MAVLink(Sink(), srcSystem=sys_id, srcComponent=comp_id)
    m.robust_parsing = True
    if key is not None:
        m.signing.secret_key = key
        m.signing.sign_outgoing = True
        m.signing.link_id = 0
        m.signing.timestamp = int((time.time() - SIGNING_EPOCH) * 100_000)
    return m


def pack(m, msg, v1=False):
    """`msg` as bytes from endpoint `m` (MAVLink 1 with v1), advancing its sequence number."""
    buf = msg.pack(m, force_mavlink1=v1)
    m.seq = (m.seq + 1) % 256
    return bytes(buf)
