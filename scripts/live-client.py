#!/usr/bin/env python3
"""A minimal Foxglove WebSocket client (standard library only) for measuring `sbw run --live`:
connects to ws://HOST:PORT, subscribes to every advertised channel, reads until the server
closes, prints the message count per topic as JSON on stdout.

Usage: live-client.py HOST:PORT [TIMEOUT_S]   (retries the connection until TIMEOUT_S)
"""
import base64, json, os, socket, struct, sys, time


def send_text(sock, text):
    data = text.encode()
    mask = os.urandom(4)
    head = bytes([0x81])
    n = len(data)
    if n < 126:
        head += bytes([0x80 | n])
    elif n < 65536:
        head += bytes([0x80 | 126]) + struct.pack(">H", n)
    else:
        head += bytes([0x80 | 127]) + struct.pack(">Q", n)
    sock.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))


def read_exact(f, n):
    b = f.read(n)
    if len(b) < n:
        raise EOFError
    return b


def frames(f):
    while True:
        b0, b1 = read_exact(f, 2)
        n = b1 & 0x7F
        if n == 126:
            n = struct.unpack(">H", read_exact(f, 2))[0]
        elif n == 127:
            n = struct.unpack(">Q", read_exact(f, 8))[0]
        yield b0 & 0x0F, read_exact(f, n)


def main():
    host, port = sys.argv[1].rsplit(":", 1)
    timeout = float(sys.argv[2]) if len(sys.argv) > 2 else 30.0
    until = time.time() + timeout
    while True:
        try:
            sock = socket.create_connection((host, int(port)))
            break
        except OSError:
            if time.time() > until:
                raise
            time.sleep(0.05)
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall((f"GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n"
                  f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                  "Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n").encode())
    f = sock.makefile("rb")
    while f.readline() not in (b"\r\n", b""):
        pass
    topic, count = {}, {}
    try:
        for op, payload in frames(f):
            if op == 1:
                msg = json.loads(payload)
                if msg.get("op") == "advertise":
                    subs = []
                    for c in msg["channels"]:
                        topic[c["id"]] = c["topic"]
                        subs.append({"id": c["id"], "channelId": c["id"]})
                    send_text(sock, json.dumps({"op": "subscribe", "subscriptions": subs}))
            elif op == 2 and payload[:1] == b"\x01":
                t = topic.get(struct.unpack("<I", payload[1:5])[0], "?")
                count[t] = count.get(t, 0) + 1
            elif op == 8:
                break
    except (EOFError, ConnectionError):
        pass
    print(json.dumps(count))


main()
