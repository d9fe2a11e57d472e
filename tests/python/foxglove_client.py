#!/usr/bin/env python3
"""What a Foxglove client sees of a MATE episode, with third-party code only.

  foxglove_client.py recording EPISODE.mcap
      Reads the file with the `mcap` + `mcap-protobuf-support` readers, decodes one
      foxglove.CompressedImage (and decodes its JPEG with ffmpeg, checking it has the size of the
      camera's foxglove.CameraCalibration) and one foxglove.SceneUpdate of robot links.

  foxglove_client.py live ws://HOST:PORT [--timeout S] [--linger S]
      Speaks the Foxglove WebSocket protocol (`foxglove.sdk.v1`, formerly `foxglove.websocket.v1`,
      as the Foxglove app does)
      with the `websockets` package: reads the advertised channels, subscribes to every one, and
      waits until it has decoded (protobuf, from the advertised schema) a message on a camera, a
      robot state and a robot links channel. Prints what it saw as JSON on stdout once it is
      connected ("connected") and at the end (the summary).

Exits 1 with the reason on the first violation.
"""
import argparse
import asyncio
import base64
import json
import struct
import subprocess
import sys

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory


def fail(msg):
    print(f"foxglove_client: {msg}", file=sys.stderr)
    sys.exit(1)


def jpeg_size(data):
    """Decodes a JPEG with ffmpeg; returns (width, height) of the decoded image."""
    probe = subprocess.run(
        ["ffprobe", "-v", "error", "-f", "jpeg_pipe", "-i", "-",
         "-show_entries", "stream=width,height", "-of", "json"],
        input=data, capture_output=True, check=True)
    stream = json.loads(probe.stdout)["streams"][0]
    width, height = stream["width"], stream["height"]
    pixels = subprocess.run(
        ["ffmpeg", "-loglevel", "error", "-f", "jpeg_pipe", "-i", "-",
         "-f", "rawvideo", "-pix_fmt", "rgb24", "-"],
        input=data, capture_output=True, check=True).stdout
    if len(pixels) != width * height * 3:
        fail(f"JPEG decodes to {len(pixels)} bytes, not {width}x{height} RGB")
    return width, height


def count_primitives(entity):
    return len(entity.cubes) + len(entity.cylinders) + len(entity.spheres)


def recording(path):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    schemas = {}
    image = calibration = links = None
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, _message, decoded in reader.iter_decoded_messages():
            schemas[channel.topic] = schema.name
            if schema.name == "foxglove.CompressedImage" and image is None:
                image = (channel.topic, decoded)
            elif schema.name == "foxglove.CameraCalibration" and calibration is None:
                calibration = (channel.topic, decoded)
            elif (schema.name == "foxglove.SceneUpdate" and channel.topic.endswith("/links")
                  and links is None):
                links = (channel.topic, decoded)
    if image is None:
        fail("no foxglove.CompressedImage in the file")
    if calibration is None:
        fail("no foxglove.CameraCalibration in the file")
    if links is None:
        fail("no foxglove.SceneUpdate of robot links in the file")
    topic, img = image
    if img.format != "jpeg":
        fail(f"{topic}: format {img.format!r}")
    if calibration[0] != topic + "/calibration":
        fail(f"calibration {calibration[0]} is not beside {topic}")
    cal = calibration[1]
    width, height = jpeg_size(bytes(img.data))
    if (width, height) != (cal.width, cal.height):
        fail(f"JPEG is {width}x{height}, calibration says {cal.width}x{cal.height}")
    if len(cal.K) != 9 or cal.K[0] <= 0:
        fail(f"calibration K {list(cal.K)}")
    update = links[1]
    entities = {e.id: count_primitives(e) for e in update.entities}
    print(json.dumps({
        "channels": schemas,
        "image": {"topic": topic, "format": img.format, "frame_id": img.frame_id,
                  "width": width, "height": height},
        "calibration": {"topic": calibration[0], "width": cal.width, "height": cal.height,
                        "fx": cal.K[0]},
        "links": {"topic": links[0], "entities": entities},
    }))


def message_class(schema_name, schema_b64):
    """A protobuf message class built from a channel's advertised FileDescriptorSet."""
    fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(schema_b64))
    pool = descriptor_pool.DescriptorPool()
    for fd in fds.file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))


async def live(url, timeout, linger):
    import websockets

    channels = {}  # channel id -> advertised channel
    classes = {}  # subscription id -> (topic, schema, class)
    received = {}  # topic -> messages decoded
    seen = {"camera": None, "state": None, "links": None}
    # `foxglove.sdk.v1` is the current name of `foxglove.websocket.v1` (same messages, schemas
    # inline in `advertise`): offer both.
    offered = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
    async with websockets.connect(url, subprotocols=offered, max_size=None) as ws:
        if ws.subprotocol not in offered:
            fail(f"server chose subprotocol {ws.subprotocol!r}")
        print(json.dumps({"connected": url, "subprotocol": ws.subprotocol}), flush=True)
        server_info = None
        next_sub = 1

        async def step():
            nonlocal server_info, next_sub
            frame = await ws.recv()
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg["op"] == "serverInfo":
                    server_info = msg
                elif msg["op"] == "advertise":
                    subs = []
                    for ch in msg["channels"]:
                        channels[ch["id"]] = ch
                        if ch["encoding"] != "protobuf":
                            fail(f"{ch['topic']}: encoding {ch['encoding']}")
                        classes[next_sub] = (ch["topic"], ch["schemaName"],
                                             message_class(ch["schemaName"], ch["schema"]))
                        subs.append({"id": next_sub, "channelId": ch["id"]})
                        next_sub += 1
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                elif msg["op"] == "unadvertise":
                    for cid in msg["channelIds"]:
                        channels.pop(cid, None)
                return
            # Binary: opcode 1 = message data (u32 subscription id, u64 receive time, payload).
            if frame[0] != 1:
                return
            sub_id, _time = struct.unpack_from("<IQ", frame, 1)
            topic, schema, cls = classes[sub_id]
            decoded = cls.FromString(frame[13:])
            received[topic] = received.get(topic, 0) + 1
            if schema == "foxglove.CompressedImage" and seen["camera"] is None:
                w, h = jpeg_size(bytes(decoded.data)) if decoded.format == "jpeg" else (0, 0)
                seen["camera"] = {"topic": topic, "format": decoded.format,
                                  "width": w, "height": h}
            elif schema == "mate.v1.RobotState" and seen["state"] is None:
                seen["state"] = {"topic": topic, "tick": decoded.tick,
                                 "joints": len(decoded.body_joint_position_rad)}
            elif schema == "foxglove.SceneUpdate" and topic.endswith("/links") \
                    and seen["links"] is None and decoded.entities:
                seen["links"] = {"topic": topic,
                                 "entities": len(decoded.entities),
                                 "primitives": sum(count_primitives(e)
                                                   for e in decoded.entities)}

        async def until_seen():
            while not all(seen.values()):
                await step()

        try:
            await asyncio.wait_for(until_seen(), timeout)
        except asyncio.TimeoutError:
            fail(f"timed out; seen {seen}; received {received}; "
                 f"advertised {sorted(c['topic'] for c in channels.values())}")
        # Keep reading a while: channels advertised later (calibrations come once a second,
        # other robots' cameras) are part of what the session shows.
        async def forever():
            while True:
                await step()

        try:
            await asyncio.wait_for(forever(), linger)
        except asyncio.TimeoutError:
            pass
        if server_info is None:
            fail("no serverInfo")
    print(json.dumps({
        "subprotocol": ws.subprotocol,
        "server": server_info.get("name"),
        "channels": {c["topic"]: c["schemaName"] for c in channels.values()},
        "received": received,
        "seen": seen,
    }), flush=True)


def main():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="mode", required=True)
    rec = sub.add_parser("recording")
    rec.add_argument("path")
    lv = sub.add_parser("live")
    lv.add_argument("url")
    lv.add_argument("--timeout", type=float, default=90.0)
    lv.add_argument("--linger", type=float, default=3.0,
                    help="seconds to keep reading once everything was seen")
    args = ap.parse_args()
    if args.mode == "recording":
        recording(args.path)
    else:
        asyncio.run(live(args.url, args.timeout, args.linger))


if __name__ == "__main__":
    main()
