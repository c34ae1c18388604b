#!/usr/bin/env python3
"""A minimal Foxglove WebSocket client (foxglove.websocket.v1) for measuring the live view.

Standard library only: connects to ADDR (retrying for 60 s while the stack starts), subscribes
to every advertised channel, counts messages per topic until the server closes, and prints one
JSON line: counts, the /joint_states (or /state) ticks received and their steps, the bytes of
every messageData frame, the received rate, and this client's own CPU time. Usage:
    scripts/live_client.py 127.0.0.1:8765
docs/PERFORMANCE.md ("The live view of an n-joint run at 1 kHz") has the figures it gave.
"""
import socket, base64, os, struct, json, sys, time
addr = sys.argv[1]; host, port = addr.split(':')
t0 = time.time()
while True:
    try:
        s = socket.create_connection((host, int(port))); break
    except OSError:
        if time.time() - t0 > 60: raise
        time.sleep(0.1)
key = base64.b64encode(os.urandom(16)).decode()
s.sendall((f"GET / HTTP/1.1\r\nHost: {addr}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
           f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
           "Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n").encode())
f = s.makefile('rb')
while f.readline() not in (b'\r\n', b''): pass
def read_exact(n):
    b = f.read(n)
    if b is None or len(b) < n: raise EOFError
    return b
def frame():
    h = read_exact(2); op = h[0] & 0x0f; n = h[1] & 0x7f
    if n == 126: n = struct.unpack('>H', read_exact(2))[0]
    elif n == 127: n = struct.unpack('>Q', read_exact(8))[0]
    return op, read_exact(n)
def send_text(t):
    p = t.encode(); m = os.urandom(4)
    hdr = bytes([0x81]) + (bytes([0x80 | len(p)]) if len(p) < 126 else bytes([0x80 | 126]) + struct.pack('>H', len(p)))
    s.sendall(hdr + m + bytes(b ^ m[i % 4] for i, b in enumerate(p)))
info = json.loads(frame()[1]); adv = json.loads(frame()[1])
topic = {c['id']: c['topic'] for c in adv['channels']}
send_text(json.dumps({"op": "subscribe", "subscriptions": [{"id": i, "channelId": i} for i in topic]}))
nbytes = 0; counts = {}; ticks = []; t_first = t_last = None
try:
    while True:
        op, p = frame()
        if op == 8: break
        if op != 2: continue
        nbytes += len(p)
        sub = struct.unpack('<I', p[1:5])[0]; t = topic[sub]
        counts[t] = counts.get(t, 0) + 1
        if t == '/joint_states' or t == '/state':
            ticks.append(json.loads(p[13:])['header']['tick'])
            now = time.time(); t_first = t_first or now; t_last = now
except (EOFError, ConnectionError):
    pass
steps = sorted(set(b - a for a, b in zip(ticks, ticks[1:])))
print(json.dumps({"counts": counts, "states": len(ticks), "steps": steps, "bytes": nbytes, "client_cpu_s": time.process_time(), "span_s": (t_last - t_first) if t_first else None,
                  "rate_hz": (len(ticks) - 1) / (t_last - t_first) if len(ticks) > 1 else None}))
