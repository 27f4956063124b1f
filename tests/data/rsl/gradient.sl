/* gradient (for Aqsis's bake example, written here): the image over a
 * vertical blend from TopColor at the top to BottomColor at the bottom;
 * MidPoint moves the blend's middle, Sharpness narrows it. */
imager gradient(color TopColor = color (0, 0, 0.8); color BottomColor = color (0.023, 0.26, 0.09);
                float Sharpness = 0; float MidPoint = 0.5;)
{
    uniform float res[3] = {1, 1, 1};
    option("Format", res);
    float y = clamp(ycomp(P) / res[1], 0, 1);
    /* Bias towards MidPoint, then a smoothstep as sharp as asked. */
    float f = pow(y, log(clamp(1 - MidPoint, 0.001, 0.999)) / log(0.5));
    f = mix(f, smoothstep(Sharpness * .495, 1 - Sharpness * .495, f), Sharpness);
    Ci += (1 - alpha) * mix(TopColor, BottomColor, f);
    Oi = 1;
    alpha = 1;
}
