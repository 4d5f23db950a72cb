#!/usr/bin/env python3
"""Writes can-protocol/gyroless.dbc, the machine-readable twin of docs/protocol.md.

The layouts below are written independently of the C++ codecs; tests/interop_check.py decodes
frames made by the C++ encoders with this DBC through canmatrix (a third-party reader) and
compares every signal with the C++ decoders' values, so the two can never drift apart.

A DBC message has one fixed identifier, and the gyroless identifiers carry the cluster id
(sample frames) or the daemon's node id (outputs), so the DBC lists the ids it is generated for:

  tools/make_dbc.py                          # clusters 1..4, node ids 1..2 -> gyroless.dbc
  tools/make_dbc.py --clusters 1,2,7 --nodes 5 --out my.dbc
  tools/make_dbc.py --check gyroless.dbc     # exit 1 if the file differs from the output

Standard library only.
"""
import argparse
import math
import sys

KIND_SAMPLE = 0x0320
KIND_SEGMENT0 = 0x0324
KIND_RATE_STATE = 0x0330
KIND_ROLL_STATE = 0x0331
KIND_HEALTH = 0x1C48
EXTENDED = 0x80000000  # DBC marks 29-bit identifiers with bit 31

SENSORS = ["F0", "F1", "F2", "F3", "V1", "V2", "V3"]
PHASE_FACTOR = 2.0 * math.pi / 2**24
FLOAT_MAX = 3.4028234663852886e38
DOUBLE_MAX = 1.7976931348623157e308


class Sig:
    """One signal: byte offset and bit within the payload, Intel (little-endian) unless
    motorola, integer unless is_float."""

    def __init__(self, name, byte, length, bit=0, signed=False, factor=1, unit="", comment="",
                 is_float=False, motorola=False, values=None, phys_range=None):
        self.name, self.byte, self.bit, self.length = name, byte, bit, length
        self.signed, self.factor, self.unit, self.comment = signed, factor, unit, comment
        self.is_float, self.motorola, self.values = is_float, motorola, values
        self.phys_range = phys_range

    def start_bit(self, base_byte=0):
        byte = self.byte - base_byte
        if self.motorola:  # DBC Motorola: the most significant bit, sawtooth numbering
            return byte * 8 + 7
        return byte * 8 + self.bit

    def line(self, base_byte, receiver):
        sign = "-" if (self.signed or self.is_float) else "+"
        order = "0" if self.motorola else "1"
        if self.phys_range:
            lo, hi = self.phys_range
        elif self.is_float:
            lo, hi = (-DOUBLE_MAX, DOUBLE_MAX) if self.length == 64 else (-FLOAT_MAX, FLOAT_MAX)
        elif self.signed:
            lo, hi = -(2 ** (self.length - 1)) * self.factor, (2 ** (self.length - 1) - 1) * self.factor
        else:
            lo, hi = 0, (2**self.length - 1) * self.factor
        return ' SG_ %s : %d|%d@%s%s (%s,0) [%s|%s] "%s" %s' % (
            self.name, self.start_bit(base_byte), self.length, order, sign, fmt(self.factor),
            fmt(lo), fmt(hi), self.unit, receiver)


def fmt(x):
    if isinstance(x, int):
        return str(x)
    if x == int(x) and abs(x) < 1e15:
        return str(int(x))
    return repr(float(x))


# --- cluster sample payload (64 bytes, little-endian) -------------------------------------
def sample_signals():
    s = [
        Sig("Version", 0, 8, comment="Format version, 1."),
        Sig("PhaseX", 1, 24, factor=PHASE_FACTOR, unit="rad",
            comment="Drive phase of V1 at the sampling instant: u24 fraction of a turn."),
        Sig("Timestamp", 4, 32, unit="us",
            comment="Sensor clock at the sampling instant, microseconds, wraps at 2^32."),
        Sig("PhaseY", 8, 24, factor=PHASE_FACTOR, unit="rad", comment="Drive phase of V2."),
        Sig("PhaseZ", 11, 24, factor=PHASE_FACTOR, unit="rad", comment="Drive phase of V3."),
        Sig("Counter", 14, 16, comment="Sample counter, +1 per sample, wraps at 2^16."),
    ]
    for i, name in enumerate(SENSORS):
        s.append(Sig("Sat_" + name, 16, 1, bit=2 * i, comment="Sensor %s saturated." % name))
        s.append(Sig("Fault_" + name, 16, 1, bit=2 * i + 1,
                     comment="Sensor %s self-test fault." % name))
    s.append(Sig("DriveLocked", 16, 1, bit=14, comment="Vibration drive phase locked."))
    s.append(Sig("ClockSynced", 16, 1, bit=15, comment="Sensor clock synchronised."))
    for c in range(21):
        name = SENSORS[c // 3] + "xyz"[c % 3]
        s.append(Sig(name, 18 + 2 * c, 16, signed=True, unit="count",
                     comment="ADC count, channel %s (m/s^2 = count * lsb from the configuration)." % name))
    s.append(Sig("Crc", 60, 32, comment="CRC-32C over the data id (LE) and bytes 0..59."))
    return s


def rate_state_signals():
    s = [
        Sig("Version", 0, 8, comment="Format version, 1."),
        Sig("Quality", 1, 8, values={0: "good", 1: "degraded", 2: "invalid"}),
        Sig("ClustersFused", 2, 8),
        Sig("ClustersConfigured", 3, 8),
        Sig("Counter", 4, 16, comment="+1 per rate-state frame, wraps at 2^16."),
        Sig("Flags", 6, 16, comment="Estimate flag bits 0..15 (docs/conventions.md)."),
        Sig("Timestamp", 8, 32, unit="us",
            comment="Sensor time of the sample instant, low 32 bits of the microsecond count."),
    ]
    names = [("P", "rad/s"), ("Q", "rad/s"), ("R", "rad/s"),
             ("PDot", "rad/s^2"), ("QDot", "rad/s^2"), ("RDot", "rad/s^2")]
    for i, (n, unit) in enumerate(names):
        s.append(Sig(n, 12 + 4 * i, 32, is_float=True, unit=unit))
    for i, (n, unit) in enumerate(names):
        s.append(Sig("Sigma" + n, 36 + 4 * i, 32, is_float=True, unit=unit, comment="1 sigma."))
    s.append(Sig("Crc", 60, 32, comment="CRC-32C over the data id (LE) and bytes 0..59."))
    return s


def roll_state_signals():
    return [
        Sig("Version", 0, 8, comment="Format version, 1."),
        Sig("Quality", 1, 8, values={0: "good", 1: "degraded", 2: "invalid"}),
        Sig("Counter", 2, 16,
            comment="The counter of the rate-state frame of the same estimate."),
        Sig("Flags", 4, 16, comment="Estimate flag bits 0..15 (docs/conventions.md)."),
        Sig("Reserved", 6, 16, comment="0."),
        Sig("Timestamp", 8, 32, unit="us",
            comment="Sensor time of the sample instant, low 32 bits of the microsecond count."),
        Sig("SigmaRoll", 12, 32, is_float=True, unit="rad", comment="1 sigma."),
        Sig("Roll", 16, 64, is_float=True, unit="rad",
            comment="Integrated roll rate since the filter started, not wrapped."),
        Sig("RollWrapped", 24, 32, is_float=True, unit="rad",
            comment="Roll reduced to [-pi, pi] (IEEE remainder by 2 pi)."),
        Sig("Crc", 60, 32, comment="CRC-32C over the data id (LE) and bytes 0..59."),
    ]


CLUSTER_STATES = {0: "ok", 1: "stale", 2: "excluded", 3: "sensor_fault", 4: "bad_frames",
                  5: "unseen"}
DAEMON_STATES = {0: "starting", 1: "running", 2: "degraded", 3: "no_output", 4: "stopping"}


def health_signals():
    s = [
        Sig("Version", 0, 8, comment="Format version, 1."),
        Sig("DaemonState", 1, 8, values=DAEMON_STATES),
        Sig("Counter", 2, 16),
        Sig("ClustersConfigured", 4, 8),
        Sig("FirstIndex", 5, 8, comment="Configuration index of entry 0 of this page."),
        Sig("Reserved", 6, 16, comment="0."),
        Sig("FramesReceived", 8, 32),
        Sig("FramesRejected", 12, 32),
        Sig("SamplesMissing", 16, 32),
        Sig("EstimatesPublished", 20, 32),
    ]
    for i in range(9):
        base = 24 + 4 * i
        s.append(Sig("E%d_ClusterId" % i, base, 16))
        s.append(Sig("E%d_State" % i, base + 2, 8, values=CLUSTER_STATES))
        s.append(Sig("E%d_Problems" % i, base + 3, 7,
                     comment="Bit i: sensor i (F0..V3) saturated or faulty."))
    s.append(Sig("Crc", 60, 32, comment="CRC-32C over the data id (LE) and bytes 0..59."))
    return s


# CANaerospace normal-operation data: node id, data type, service code, message code, value.
CANAS = [
    (303, "BodyPitchRate", "deg/s", "CANaerospace standard id 303: body pitch rate q, nose up +."),
    (304, "BodyRollRate", "deg/s", "CANaerospace standard id 304: body roll rate p, roll right +."),
    (305, "BodyYawRate", "deg/s", "CANaerospace standard id 305: body yaw rate r, yaw right +."),
    (1800, "BodyPitchAccel", "deg/s^2", "User-defined (UDL) id: body angular acceleration q dot."),
    (1801, "BodyRollAccel", "deg/s^2", "User-defined (UDL) id: body angular acceleration p dot."),
    (1802, "BodyYawAccel", "deg/s^2", "User-defined (UDL) id: body angular acceleration r dot."),
    (312, "BodyRollAngle", "deg", "CANaerospace standard id 312: body roll angle, roll right +; "
     "the filter's integrated roll rate, not wrapped."),
]


def canas_signals(name, unit):
    return [
        Sig("NodeId", 0, 8),
        Sig("DataType", 1, 8, values={2: "FLOAT"}),
        Sig("ServiceCode", 2, 8),
        Sig("MessageCode", 3, 8, comment="+1 per message of this identifier, wraps at 256."),
        Sig(name, 4, 32, is_float=True, motorola=True, unit=unit),
    ]


class Msg:
    def __init__(self, dbc_id, name, size, sender, receiver, signals, base_byte=0, fd=False,
                 comment=""):
        self.dbc_id, self.name, self.size, self.sender = dbc_id, name, size, sender
        self.receiver, self.signals, self.base_byte, self.fd = receiver, signals, base_byte, fd
        self.comment = comment


def messages(clusters, nodes):
    out = []
    ss = sample_signals()
    for c in clusters:
        out.append(Msg(EXTENDED | (KIND_SAMPLE << 16) | c, "Sample_C%d" % c, 64, "Cluster",
                       "Gyrolessd", ss, fd=True,
                       comment="Cluster %d sample, CAN FD (docs/protocol.md)." % c))
        for k in range(8):
            seg = [x for x in ss if 8 * k <= x.byte < 8 * k + 8]
            out.append(Msg(EXTENDED | ((KIND_SEGMENT0 + k) << 16) | c, "Seg%d_C%d" % (k, c), 8,
                           "Cluster", "Gyrolessd", seg, base_byte=8 * k,
                           comment="Cluster %d sample, classic CAN segment %d: payload bytes %d..%d."
                           % (c, k, 8 * k, 8 * k + 7)))
    for n in nodes:
        out.append(Msg(EXTENDED | (KIND_RATE_STATE << 16) | n, "RateState_N%d" % n, 64,
                       "Gyrolessd", "Vector__XXX", rate_state_signals(), fd=True,
                       comment="Rate state from node %d, CAN FD, body frame." % n))
        out.append(Msg(EXTENDED | (KIND_ROLL_STATE << 16) | n, "RollState_N%d" % n, 64,
                       "Gyrolessd", "Vector__XXX", roll_state_signals(), fd=True,
                       comment="Roll state of node %d's motion-model filter, CAN FD." % n))
        out.append(Msg(EXTENDED | (KIND_HEALTH << 16) | n, "Health_N%d" % n, 64, "Gyrolessd",
                       "Vector__XXX", health_signals(), fd=True,
                       comment="Health of node %d, CAN FD, low rate." % n))
    for ident, name, unit, comment in CANAS:
        out.append(Msg(ident, "CANAS_" + name, 8, "Gyrolessd", "Vector__XXX",
                       canas_signals(name, unit), comment=comment))
    return out


def dbc_text(clusters, nodes):
    msgs = messages(clusters, nodes)
    lines = [
        'VERSION "gyroless 1"',
        "",
        "NS_ :",
        "    CM_", "    BA_DEF_", "    BA_", "    VAL_", "    BA_DEF_DEF_", "    SIG_VALTYPE_",
        "",
        "BS_:",
        "",
        "BU_: Cluster Gyrolessd",
        "",
    ]
    for m in msgs:
        lines.append("BO_ %d %s: %d %s" % (m.dbc_id, m.name, m.size, m.sender))
        for s in m.signals:
            lines.append(s.line(m.base_byte, m.receiver))
        lines.append("")
    lines.append('CM_ "gyroless CAN protocol version 1: cluster samples in, CANaerospace, rate '
                 'state, roll state and health out. Generated by can-protocol/tools/make_dbc.py; the text '
                 'is docs/protocol.md. Multi-byte fields are little-endian except the '
                 'CANaerospace data (big-endian).";')
    for m in msgs:
        lines.append('CM_ BO_ %d "%s";' % (m.dbc_id, m.comment))
        for s in m.signals:
            if s.comment:
                lines.append('CM_ SG_ %d %s "%s";' % (m.dbc_id, s.name, s.comment))
    formats = ['"StandardCAN"', '"ExtendedCAN"'] + ['"reserved"'] * 12 + \
              ['"StandardCAN_FD"', '"ExtendedCAN_FD"']
    lines.append('BA_DEF_ BO_ "VFrameFormat" ENUM %s;' % ",".join(formats))
    lines.append('BA_DEF_ BO_ "CANFD_BRS" ENUM "0","1";')
    lines.append('BA_DEF_ "BusType" STRING ;')
    lines.append('BA_DEF_DEF_ "VFrameFormat" "StandardCAN";')
    lines.append('BA_DEF_DEF_ "CANFD_BRS" "1";')
    lines.append('BA_DEF_DEF_ "BusType" "CAN FD";')
    lines.append('BA_ "BusType" "CAN FD";')
    for m in msgs:
        extended = bool(m.dbc_id & EXTENDED)
        fmt_index = (15 if m.fd else 1) if extended else (14 if m.fd else 0)
        lines.append('BA_ "VFrameFormat" BO_ %d %d;' % (m.dbc_id, fmt_index))
        if m.fd:
            lines.append('BA_ "CANFD_BRS" BO_ %d 1;' % m.dbc_id)
    for m in msgs:
        for s in m.signals:
            if s.values:
                pairs = " ".join('%d "%s"' % (k, v) for k, v in sorted(s.values.items()))
                lines.append("VAL_ %d %s %s ;" % (m.dbc_id, s.name, pairs))
    for m in msgs:
        for s in m.signals:
            if s.is_float:  # 1: IEEE single, 2: IEEE double
                lines.append("SIG_VALTYPE_ %d %s : %d;" % (m.dbc_id, s.name,
                                                          2 if s.length == 64 else 1))
    return "\n".join(lines) + "\n"


def id_list(text, lo, hi):
    ids = [int(x, 0) for x in text.split(",") if x.strip()]
    for i in ids:
        if not lo <= i <= hi:
            raise SystemExit("id %d out of range %d..%d" % (i, lo, hi))
    return ids


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clusters", default="1,2,3,4", help="cluster ids (0..65535)")
    ap.add_argument("--nodes", default="1,2", help="daemon node ids (1..255)")
    ap.add_argument("--out", help="write here (default: stdout)")
    ap.add_argument("--check", help="compare with this file; exit 1 if different")
    a = ap.parse_args()
    text = dbc_text(id_list(a.clusters, 0, 65535), id_list(a.nodes, 1, 255))
    if a.check:
        with open(a.check, encoding="ascii") as f:
            current = f.read()
        if current != text:
            print("%s is not what tools/make_dbc.py generates; regenerate it with\n"
                  "  can-protocol/tools/make_dbc.py --out %s" % (a.check, a.check))
            return 1
        print("%s is up to date" % a.check)
        return 0
    if a.out:
        with open(a.out, "w", encoding="ascii") as f:
            f.write(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
