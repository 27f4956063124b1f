/* MOSAICbackground (for the lucille scene exported by Blender's MOSAIC,
 * written here): the image over bgcolor. */
imager MOSAICbackground(color bgcolor = color (1, 1, 1);)
{
    Ci += (1 - alpha) * bgcolor;
    Oi = 1;
    alpha = 1;
}
