#!/usr/bin/env python3
"""A TCP delay line on loopback, for bench/bridge_fig5.sh: listens on LISTEN_PORT, connects
each accepted connection to TARGET_PORT, and forwards the bytes both ways, each chunk held
DELAY_MS after it was read (order kept, no bandwidth limit). It stands in for `tc qdisc ... netem
delay`, which this machine's kernel lacks (CONFIG_NET_SCH_NETEM is not set).

    delay_proxy.py LISTEN_PORT TARGET_PORT DELAY_MS

Prints "ready" on stdout once it listens. The delay it adds is DELAY_MS plus the event loop's
own wake-up latency (sub-millisecond on an idle machine; more under load).
"""
import asyncio
import sys


async def pump(reader, writer, delay):
    loop = asyncio.get_running_loop()
    queue = asyncio.Queue()

    async def read():
        while True:
            data = await reader.read(65536)
            queue.put_nowait((loop.time() + delay, data))
            if not data:
                return

    async def write():
        while True:
            due, data = await queue.get()
            wait = due - loop.time()
            if wait > 0:
                await asyncio.sleep(wait)
            if not data:
                writer.close()
                return
            writer.write(data)
            await writer.drain()

    try:
        await asyncio.gather(read(), write())
    except (ConnectionError, OSError):
        writer.close()


async def main():
    listen, target, delay_ms = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
    delay = delay_ms / 1000.0

    async def serve(cr, cw):
        try:
            tr, tw = await asyncio.open_connection("127.0.0.1", target)
        except OSError:
            cw.close()
            return
        for s in (cw, tw):
            sock = s.get_extra_info("socket")
            if sock is not None:
                import socket

                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        await asyncio.gather(pump(cr, tw, delay), pump(tr, cw, delay))

    server = await asyncio.start_server(serve, "127.0.0.1", listen)
    print("ready", flush=True)
    async with server:
        await server.serve_forever()


if __name__ == "__main__":
    asyncio.run(main())
