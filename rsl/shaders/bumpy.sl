/* bumpy: P moves along N by Km times an amplitude from a texture, or from
 * RSL's noise over (s, t) at `frequency` when no texture is named. */
displacement bumpy(float Km = 1; string texturename = ""; float frequency = 4;)
{
    float amp;
    if (texturename != "")
        amp = float texture(texturename);
    else
        amp = noise(point (s * frequency, t * frequency, 0.37));
    P += Km * amp * normalize(N);
    N = calculatenormal(P);
}
