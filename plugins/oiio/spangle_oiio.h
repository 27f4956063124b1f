#pragma once
/// \file
/// OpenImageIO's services for spangle, in a module of their own
/// (spangle_oiio.so) that is loaded the first time a texture is looked up,
/// a PNG is written or images are compared: Debian's OpenImageIO brings 260
/// shared libraries, and a scene with neither textures nor PNG output need
/// not pay for loading them. A plain C interface, so that nothing of OIIO
/// leaks into the renderer.
///
/// Every function returns 0 on success, else writes a message into err.

#ifdef __cplusplus
extern "C" {
#endif

#define SPANGLE_OIIO_VERSION 2

typedef struct SpOiioTexInfo {
  int nchannels;
  int integer;          /* 8- or 16-bit integer pixels */
  char colorspace[64];  /* oiio:ColorSpace, "" if none */
  int width, height;    /* of the largest level (version 2) */
  int tiled;            /* stored in tiles (read tile by tile) */
  int mipmapped;        /* with MIP levels of its own (no automip) */
} SpOiioTexInfo;

typedef struct SpOiio {
  int version;

  /* A texture system shared by every thread (automip on). */
  void* (*ts_create)(void);
  void (*ts_release)(void* ts);
  int (*ts_info)(void* ts, const char* path, SpOiioTexInfo* info, char* err, int errlen);
  /* n filtered lookups, periodic wrap; out: n * nch floats. */
  int (*ts_texture)(void* ts, const char* path, int firstchannel, int nch, int n, const float* s, const float* t,
                    const float* dsdx, const float* dtdx, const float* dsdy, const float* dtdy, float* out);
  /* n lookups by direction (3 floats each, world space). */
  int (*ts_environment)(void* ts, const char* path, int firstchannel, int nch, int n, const float* R,
                        const float* dRdx, const float* dRdy, float* out);

  /* Reads every channel of an image as float; free the pixels with free_pixels. */
  int (*read_image)(const char* path, int* width, int* height, int* nch, float** pixels, char* err, int errlen);
  void (*free_pixels)(float* pixels);
  /* A tiled (64), mip-mapped, half float, zip OpenEXR texture from float pixels. */
  int (*make_texture)(const float* pixels, int width, int height, int nch, const char* path, char* err, int errlen);

  /* An 8-bit RGBA PNG, written row by row: open, rows in order, close. */
  /* An 8-bit RGBA image written row by row, its format from the path's
   * extension (.png, .tif): the png and tiff display drivers. */
  void* (*png_open)(const char* path, int width, int height, const char* software, char* err, int errlen);
  int (*png_rows)(void* png, int y0, int y1, const unsigned char* rgba, char* err, int errlen);
  int (*png_close)(void* png, int abandon, char* err, int errlen);

  /* Reads every subimage, MIP level, scanline and tile of an image file;
   * 0 if all of it reads (version 2: a file is trusted only when whole). */
  int (*verify_image)(const char* path, char* err, int errlen);

  /* Pixel comparison (ImageBufAlgo::compare) of two image files. */
  int (*compare)(const char* a, const char* b, float failthresh, double* rms, double* maxerr, double* psnr,
                 double* fraction_failed, char* err, int errlen);
} SpOiio;

/* The module's entry point. */
const SpOiio* spangle_oiio(void);
typedef const SpOiio* (*SpOiioEntry)(void);

#ifdef __cplusplus
}
#endif
