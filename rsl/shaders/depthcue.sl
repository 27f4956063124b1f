/* depthcue: towards `background` linearly in depth(P). */
volume depthcue(float mindistance = 0; float maxdistance = 1; color background = 0;)
{
    float x;
    if (maxdistance > mindistance)
        x = (depth(P) - mindistance) / (maxdistance - mindistance);
    else
        x = depth(P) >= mindistance ? 1 : 0;
    float d = clamp(x, 0, 1);
    Ci = mix(Ci, background, d);
    Oi = mix(Oi, color (1, 1, 1), d);
}
