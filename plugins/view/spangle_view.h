#pragma once
/// \file
/// --view's web page server in a module of its own (spangle_view.so): it
/// brings cpp-httplib with OpenSSL, zlib and Brotli, which a render without
/// --view need not load. A plain C interface; every function but open is
/// given the handle open returned.

#ifdef __cplusplus
extern "C" {
#endif

#define SPANGLE_VIEW_VERSION 1

typedef struct SpView {
  int version;
  /* Listens on 127.0.0.1:port (0: any free one) under a random token; the
   * page's address into url. NULL (and why into err) if it cannot. */
  void* (*open)(int port, char* url, int urllen, char* err, int errlen);
  /* A new frame of width x height pixels: the page starts afresh. */
  void (*begin_frame)(void* v, int frame, int width, int height);
  /* How many buckets the frame has. */
  void (*total)(void* v, int buckets);
  /* A finished bucket: rgba (premultiplied, scene-linear) of the tile at
   * (tx, ty), tw x th pixels, of which [x0, x1) x [y0, y1) are the image's. */
  void (*bucket)(void* v, const float* rgba, int tx, int ty, int tw, int th, int x0, int y0, int x1, int y1);
  void (*end_frame)(void* v);
  /* The sequence is over: the page says so. */
  void (*finish)(void* v);
  /* Stops serving and frees it. */
  void (*close)(void* v);
} SpView;

const SpView* spangle_view(void);
typedef const SpView* (*SpViewEntry)(void);

#ifdef __cplusplus
}
#endif
