"""A fault-injecting UDP proxy for the system tests: a bad network between a MAVLink peer and
the bridge, on loopback only.

The peer sends to the proxy's `address`; the proxy forwards from its own socket to `target`,
and forwards what comes back to the peer (the last address the peer sent from), as a router
would. Each direction ("up": peer to target, "down": back) has its own faults and its own
seeded random generator, drawn in the same order for every datagram, so a seed repeats the
same fault decisions datagram for datagram:

- `loss`: the probability that a datagram is dropped;
- `duplicate`: the probability that it is delivered twice (the copy delayed independently);
- `reorder`: the probability that it is held back an extra `jitter` (so later ones overtake it);
- `jitter`: every delivery is delayed by a uniform 0 ... `jitter` s (which reorders too);
- `corrupt`: the probability that each byte is replaced by another value (XOR with 1 ... 255);
- `corrupt_datagrams`: the probability that one byte of a datagram (anywhere) is replaced;
- an outage (`outage(seconds)`): every datagram in both directions dropped until it is over.

Everything is counted per direction (`counts`): received, forwarded (sent on, copies
included), lost, outage (dropped by the outage), duplicated, corrupted (datagrams with at least
one byte changed; those datagrams' copies count once), corrupted_bytes, reordered (delivered
after a datagram received later). With `keep` the delivered datagrams are kept, in delivery
order, with whether each was corrupted (`delivered`).
"""

import heapq
import random
import select
import socket
import threading
import time


class Faults:
    def __init__(self, loss=0.0, duplicate=0.0, reorder=0.0, jitter=0.0, corrupt=0.0, corrupt_datagrams=0.0):
        self.loss, self.duplicate, self.reorder = loss, duplicate, reorder
        self.jitter, self.corrupt, self.corrupt_datagrams = jitter, corrupt, corrupt_datagrams


# The bad network: 20 % loss, 10 % duplicated, 10 % held back, 0-50 ms jitter, and 1 % corrupted
# read two ways: 1 % of the datagrams with one byte changed (BAD), or each byte changed with
# probability 1 % (BAD_BYTES: a 250-byte datagram of the bridge's sensors is then hit 92 % of
# the time).
BAD = dict(loss=0.2, duplicate=0.1, reorder=0.1, jitter=0.05, corrupt_datagrams=0.01)
BAD_BYTES = dict(loss=0.2, duplicate=0.1, reorder=0.1, jitter=0.05, corrupt=0.01)
CLEAN = Faults()


class Direction:
    def __init__(self, faults, seed, keep):
        self.f = faults
        self.rng = random.Random(seed)
        self.counts = dict(received=0, forwarded=0, lost=0, outage=0, duplicated=0, corrupted=0,
                           corrupted_bytes=0, reordered=0)
        self.keep = keep
        self.delivered = []      # (bytes, corrupted) in delivery order, with `keep`
        self.received_index = 0
        self.last_index = -1     # the highest receive index delivered so far

    def plan(self, data):
        """What happens to one datagram: a list of (delay s, bytes, corrupted). Every random
        number is drawn whatever the outcome, so the generator stays in step."""
        f, r = self.f, self.rng
        lost = r.random() < f.loss
        dup = r.random() < f.duplicate
        held = r.random() < f.reorder
        delays = [r.uniform(0.0, f.jitter) + (f.jitter if held else 0.0), r.uniform(0.0, f.jitter)]
        out = bytearray(data)
        changed = 0
        hit, at, flip = r.random() < f.corrupt_datagrams, r.random(), r.randrange(1, 256)
        if hit and out:
            out[int(at * len(out))] ^= flip
            changed += 1
        if f.corrupt > 0:
            for i in range(len(out)):
                if r.random() < f.corrupt:
                    out[i] ^= r.randrange(1, 256)
                    changed += 1
        self.counts["received"] += 1
        if lost:
            self.counts["lost"] += 1
            return []
        if changed:
            self.counts["corrupted"] += 1
            self.counts["corrupted_bytes"] += changed
        plan = [(delays[0], bytes(out), bool(changed))]
        if dup:
            self.counts["duplicated"] += 1
            plan.append((delays[1], bytes(out), bool(changed)))
        return plan


class FaultyLink:
    """The proxy, serving on its own thread from construction until `close()`."""

    def __init__(self, target, up=CLEAN, down=CLEAN, seed=1, keep=False):
        self.target = target
        self.peer_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.peer_side.bind(("127.0.0.1", 0))
        self.target_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.target_side.bind(("127.0.0.1", 0))
        self.address = self.peer_side.getsockname()
        self.up = Direction(up, f"{seed}/up", keep)
        self.down = Direction(down, f"{seed}/down", keep)
        self.peer = None
        self.lock = threading.Lock()
        self.outage_until = 0.0
        self.outages = []        # (start, end) monotonic, for the record
        self.queue = []          # (due, n, receive index, bytes, corrupted, direction)
        self.n = 0
        self.stopped = False
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def outage(self, seconds):
        """Drops everything in both directions from now for `seconds`."""
        with self.lock:
            now = time.monotonic()
            self.outage_until = now + seconds
            self.outages.append((now, now + seconds))

    def in_outage(self):
        return time.monotonic() < self.outage_until

    def counts(self):
        with self.lock:
            return {"up": dict(self.up.counts), "down": dict(self.down.counts)}

    def close(self):
        self.stopped = True
        self.thread.join(timeout=5)
        self.peer_side.close()
        self.target_side.close()

    def _take(self, sock, direction):
        try:
            data, sender = sock.recvfrom(65536)
        except (BlockingIOError, ConnectionRefusedError):
            return
        with self.lock:
            if direction is self.up:
                self.peer = sender
            index = direction.received_index
            direction.received_index += 1
            now = time.monotonic()
            if now < self.outage_until:
                direction.counts["received"] += 1
                direction.counts["outage"] += 1
                return
            for delay, data, corrupted in direction.plan(data):
                heapq.heappush(self.queue, (now + delay, self.n, index, data, corrupted, direction))
                self.n += 1

    def _deliver(self, now):
        while self.queue and self.queue[0][0] <= now:
            _, _, index, data, corrupted, direction = heapq.heappop(self.queue)
            if direction is self.up:
                sock, to = self.target_side, self.target
            else:
                sock, to = self.peer_side, self.peer
            if to is None:
                continue
            try:
                sock.sendto(data, to)
            except OSError:
                continue
            with self.lock:
                direction.counts["forwarded"] += 1
                if index < direction.last_index:
                    direction.counts["reordered"] += 1
                direction.last_index = max(direction.last_index, index)
                if direction.keep:
                    direction.delivered.append((data, corrupted))

    def _serve(self):
        socks = {self.peer_side: self.up, self.target_side: self.down}
        while not self.stopped:
            now = time.monotonic()
            wait = 0.05 if not self.queue else max(0.0, min(0.05, self.queue[0][0] - now))
            ready, _, _ = select.select(list(socks), [], [], wait)
            for s in ready:
                self._take(s, socks[s])
            self._deliver(time.monotonic())
