// spangle_view.so: --view's page (spangle_view.h), served by cpp-httplib.
#include "spangle_view.h"

#include <httplib.h>

#include <cstdio>
#include <cstdlib>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <mutex>
#include <random>
#include <thread>
#include <vector>

namespace {

/// The page: polls state, fetches the buckets done since its last look,
/// keeps the frame's floats and draws them through an exposure (stops) and
/// the sRGB curve, one channel or all. #stats says what it holds (frame,
/// buckets, the mean of each channel over the frame) for tests and users.
const char* kPage = R"html(<!doctype html>
<html><head><meta charset="utf-8"><title>spangle</title>
<style>
body { background: #222; color: #ddd; font: 13px sans-serif; margin: 12px; }
canvas { background: repeating-conic-gradient(#444 0 25%, #555 0 50%) 0 0 / 16px 16px; image-rendering: pixelated; }
#bar { margin-bottom: 8px; } label { margin-right: 16px; } pre { color: #9a9; }
</style></head><body>
<div id="bar">
<label>exposure <input id="exposure" type="range" min="-8" max="8" step="0.1" value="0">
<span id="ev">0.0</span> stops</label>
<label>channel <select id="channel"><option value="rgb">RGB</option><option value="r">R</option>
<option value="g">G</option><option value="b">B</option><option value="a">A</option></select></label>
<span id="status">waiting for the first bucket</span>
</div>
<canvas id="image" width="1" height="1"></canvas>
<pre id="stats"></pre>
<script>
const base = location.pathname.replace(/\/+$/, '');
const canvas = document.getElementById('image'), ctx = canvas.getContext('2d');
let frame = -1, seq = 0, W = 0, H = 0, px = null, img = null, tiles = 0, done = false;
function encode(v) {
  v = Math.min(1, Math.max(0, v));
  return 255 * (v <= 0.0031308 ? 12.92 * v : 1.055 * Math.pow(v, 1 / 2.4) - 0.055);
}
function draw(x0, y0, w, h) {
  const gain = Math.pow(2, parseFloat(document.getElementById('exposure').value));
  const ch = document.getElementById('channel').value;
  for (let y = y0; y < y0 + h; ++y)
    for (let x = x0; x < x0 + w; ++x) {
      const i = (y * W + x) * 4;
      let r = px[i] * gain, g = px[i + 1] * gain, b = px[i + 2] * gain, a = px[i + 3];
      if (ch === 'r') g = b = r; else if (ch === 'g') r = b = g; else if (ch === 'b') r = g = b;
      else if (ch === 'a') r = g = b = a;
      img.data[i] = encode(r); img.data[i + 1] = encode(g); img.data[i + 2] = encode(b);
      img.data[i + 3] = ch === 'a' ? 255 : Math.round(255 * Math.min(1, Math.max(0, a)));
    }
  ctx.putImageData(img, 0, 0, x0, y0, w, h);
}
function redraw() {
  document.getElementById('ev').textContent = parseFloat(document.getElementById('exposure').value).toFixed(1);
  if (px) draw(0, 0, W, H);
}
document.getElementById('exposure').oninput = redraw;
document.getElementById('channel').onchange = redraw;
function stats() {
  const m = [0, 0, 0, 0];
  for (let i = 0; i < W * H; ++i) for (let c = 0; c < 4; ++c) m[c] += px[i * 4 + c];
  document.getElementById('stats').textContent = 'frame ' + frame + ' buckets ' + tiles + ' size ' + W + 'x' + H +
      ' mean ' + m.map(v => (v / (W * H)).toFixed(6)).join(' ') + (done ? ' done' : '');
}
async function poll() {
  try {
    const st = await (await fetch(base + '/state')).json();
    if (st.frame !== frame || st.width !== W || st.height !== H) {
      frame = st.frame; W = st.width; H = st.height; seq = 0; tiles = 0;
      px = new Float32Array(W * H * 4); canvas.width = W; canvas.height = H; img = ctx.createImageData(W, H);
    }
    if (st.seq > seq) {
      const buf = await (await fetch(base + '/tiles?since=' + seq)).arrayBuffer();
      const dv = new DataView(buf);
      const f = dv.getInt32(0, true), next = dv.getInt32(4, true), n = dv.getInt32(8, true);
      let o = 12;
      if (f === frame) {
        for (let k = 0; k < n; ++k) {
          const x = dv.getInt32(o, true), y = dv.getInt32(o + 4, true), w = dv.getInt32(o + 8, true),
                h = dv.getInt32(o + 12, true);
          o += 16;
          const v = new Float32Array(buf, o, w * h * 4);
          for (let r = 0; r < h; ++r) px.set(v.subarray(r * w * 4, (r + 1) * w * 4), ((y + r) * W + x) * 4);
          o += w * h * 16;
          draw(x, y, w, h);
          ++tiles;
        }
        seq = next;
      }
    }
    done = st.done && seq >= st.seq;
    document.getElementById('status').textContent = 'frame ' + frame + ': ' + st.buckets + ' of ' + st.total +
        ' buckets' + (st.done ? ' (the render is done)' : '');
    stats();
    if (done) document.title = 'spangle: done';
    setTimeout(poll, done ? 2000 : 200);
  } catch (e) {
    document.getElementById('status').textContent = 'the render has ended (' + e + ')';
  }
}
poll();
</script></body></html>
)html";

struct Tile {
  int seq, x0, y0, x1, y1;
};

std::string randomToken() {
  std::random_device rd;
  static const char* hex = "0123456789abcdef";
  std::string t;  // 128 random bits, as 32 hex digits
  for (int i = 0; i < 4; ++i) {
    const uint32_t v = rd();
    for (int k = 0; k < 4; ++k) {
      const uint32_t b = (v >> (8 * k)) & 255u;
      t += hex[b >> 4], t += hex[b & 15u];
    }
  }
  return t;
}

void put32(std::string& out, int32_t v) {
  char b[4];
  std::memcpy(b, &v, 4);  // little-endian on the machines spangle runs on, as the page reads it
  out.append(b, 4);
}

struct State {
  httplib::Server http;
  std::thread thread;
  std::string token, url;
  std::mutex mu;
  int frame = -1, width = 0, height = 0, seq = 0, buckets = 0, total = 0;
  bool frameDone = false, done = false;
  std::vector<float> rgba;  // the frame, W x H x 4
  std::vector<Tile> tiles;
};

void* viewOpen(int port, char* urlOut, int urllen, char* err, int errlen) {
  auto v = std::make_unique<State>();
  State& s = *v;
  s.token = randomToken();
  const std::string root = "/" + s.token;
  s.http.Get(root, [root](const httplib::Request&, httplib::Response& res) { res.set_redirect(root + "/"); });
  s.http.Get(root + "/", [](const httplib::Request&, httplib::Response& res) {
    res.set_content(kPage, "text/html; charset=utf-8");
  });
  State* sp = &s;
  s.http.Get(root + "/state", [sp](const httplib::Request&, httplib::Response& res) {
    std::lock_guard<std::mutex> lock(sp->mu);
    char buf[256];
    std::snprintf(buf, sizeof buf,
                  "{\"frame\":%d,\"width\":%d,\"height\":%d,\"seq\":%d,\"buckets\":%d,\"total\":%d,"
                  "\"frameDone\":%s,\"done\":%s}",
                  sp->frame, sp->width, sp->height, sp->seq, sp->buckets, sp->total, sp->frameDone ? "true" : "false",
                  sp->done ? "true" : "false");
    res.set_header("Cache-Control", "no-store");
    res.set_content(buf, "application/json");
  });
  s.http.Get(root + "/tiles", [sp](const httplib::Request& req, httplib::Response& res) {
    const int since = req.has_param("since") ? std::atoi(req.get_param_value("since").c_str()) : 0;
    std::string out;
    std::lock_guard<std::mutex> lock(sp->mu);
    // frame, the sequence number reached, the tiles after `since`.
    put32(out, sp->frame);
    put32(out, sp->seq);
    std::vector<const Tile*> fresh;
    for (const Tile& t : sp->tiles)
      if (t.seq > since) fresh.push_back(&t);
    put32(out, int32_t(fresh.size()));
    for (const Tile* t : fresh) {
      const int w = t->x1 - t->x0, h = t->y1 - t->y0;
      put32(out, t->x0), put32(out, t->y0), put32(out, w), put32(out, h);
      for (int y = t->y0; y < t->y1; ++y)
        out.append(reinterpret_cast<const char*>(&sp->rgba[(size_t(y) * size_t(sp->width) + size_t(t->x0)) * 4]),
                   size_t(w) * 16);
    }
    res.set_header("Cache-Control", "no-store");
    res.set_content(out, "application/octet-stream");
  });
  // Anything else (a wrong token): not found, saying nothing of what is here.
  s.http.set_error_handler([](const httplib::Request&, httplib::Response& res) { res.set_content("", "text/plain"); });
  const int bound = port > 0 ? (s.http.bind_to_port("127.0.0.1", port) ? port : -1) : s.http.bind_to_any_port("127.0.0.1");
  if (bound <= 0) {
    const std::string why = port > 0 ? "cannot listen on 127.0.0.1:" + std::to_string(port) + " (in use?)"
                                     : std::string("cannot listen on 127.0.0.1");
    std::snprintf(err, size_t(errlen), "%s", why.c_str());
    return nullptr;
  }
  s.url = "http://127.0.0.1:" + std::to_string(bound) + root + "/";
  std::snprintf(urlOut, size_t(urllen), "%s", s.url.c_str());
  s.thread = std::thread([sp] { sp->http.listen_after_bind(); });
  return v.release();
}

State& self(void* v) { return *static_cast<State*>(v); }

void viewBeginFrame(void* v, int frame, int width, int height) {
  State& s = self(v);
  std::lock_guard<std::mutex> lock(s.mu);
  s.frame = frame, s.width = width, s.height = height;
  s.seq = 0, s.buckets = 0, s.total = 0, s.frameDone = false;
  s.rgba.assign(size_t(width) * size_t(height) * 4, 0.f);
  s.tiles.clear();
}

void viewTotal(void* v, int buckets) {
  State& s = self(v);
  std::lock_guard<std::mutex> lock(s.mu);
  s.total = buckets;
}

void viewBucket(void* v, const float* rgba, int tx, int ty, int tw, int th, int x0, int y0, int x1, int y1) {
  State& s = self(v);
  std::lock_guard<std::mutex> lock(s.mu);
  x0 = std::max({x0, tx, 0}), y0 = std::max({y0, ty, 0});
  x1 = std::min({x1, tx + tw, s.width}), y1 = std::min({y1, ty + th, s.height});
  ++s.buckets;
  if (x0 >= x1 || y0 >= y1 || !rgba) return;
  for (int y = y0; y < y1; ++y)
    std::memcpy(&s.rgba[(size_t(y) * size_t(s.width) + size_t(x0)) * 4],
                &rgba[(size_t(y - ty) * size_t(tw) + size_t(x0 - tx)) * 4], size_t(x1 - x0) * 16);
  s.tiles.push_back(Tile{++s.seq, x0, y0, x1, y1});
}

void viewEndFrame(void* v) {
  State& s = self(v);
  std::lock_guard<std::mutex> lock(s.mu);
  s.frameDone = true;
}

void viewFinish(void* v) {
  State& s = self(v);
  std::lock_guard<std::mutex> lock(s.mu);
  s.frameDone = s.done = true;
}

void viewClose(void* v) {
  std::unique_ptr<State> s(static_cast<State*>(v));
  s->http.stop();
  if (s->thread.joinable()) s->thread.join();
}

const SpView kView = {SPANGLE_VIEW_VERSION, viewOpen,     viewBeginFrame, viewTotal,
                      viewBucket,           viewEndFrame, viewFinish,     viewClose};

}  // namespace

extern "C" __attribute__((visibility("default"))) const SpView* spangle_view(void) { return &kView; }
