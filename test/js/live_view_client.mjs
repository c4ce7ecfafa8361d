// A third-party client of the live view: @foxglove/ws-protocol's FoxgloveClient over the `ws`
// package's WebSocket, offering the SDK's subprotocol `foxglove.sdk.v1` (FoxgloveClient has not
// checked the subprotocol since 0.7.5). It subscribes to every channel the server advertises
// and, when the server closes the connection, writes what it received to OUT as JSON:
//   {"serverInfo": ..., "protocol": "...", "channels": [{topic, encoding, schemaName,
//    schemaEncoding, schema}], "messages": {topic: [[log time ns (string), base64], ...]},
//    "times": [ns (string), ...]}
// Usage: node live_view_client.mjs ws://127.0.0.1:PORT OUT.json
import { writeFileSync } from "node:fs";
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

const [url, out] = process.argv.slice(2);
if (!url || !out) {
  console.error("usage: node live_view_client.mjs URL OUT.json");
  process.exit(2);
}
const ws = new WebSocket(url, ["foxglove.sdk.v1"]);
const client = new FoxgloveClient({ ws });
const channels = new Map();        // channel id -> channel
const topicOfSubscription = new Map();
const messages = {};
const times = [];
let serverInfo = null;

client.on("open", () => console.log(`open ${ws.protocol}`));
client.on("serverInfo", (info) => { serverInfo = info; });
client.on("advertise", (advertised) => {
  for (const channel of advertised) {
    channels.set(channel.id, channel);
    messages[channel.topic] = [];
    topicOfSubscription.set(client.subscribe(channel.id), channel.topic);
  }
  console.log(`subscribed ${[...channels.values()].map((c) => c.topic).join(" ")}`);
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const bytes = Buffer.from(data.buffer, data.byteOffset, data.byteLength);
  messages[topicOfSubscription.get(subscriptionId)].push([timestamp.toString(),
    bytes.toString("base64")]);
});
client.on("time", ({ timestamp }) => times.push(timestamp.toString()));
client.on("error", (error) => console.error(`error ${error?.message ?? error}`));
client.on("close", (event) => {
  writeFileSync(out, JSON.stringify({
    serverInfo, protocol: ws.protocol, times, messages,
    channels: [...channels.values()].map(({ topic, encoding, schemaName, schemaEncoding,
      schema }) => ({ topic, encoding, schemaName, schemaEncoding, schema })),
  }));
  console.log(`closed ${event?.code ?? ""}`);
  process.exit(serverInfo === null ? 1 : 0);
});
