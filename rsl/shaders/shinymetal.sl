/* shinymetal: metal, plus Kr times an environment map in the mirror direction. */
surface shinymetal(float Ka = 1; float Ks = 1; float Kr = 1; float roughness = .1;
                   string texturename = "";)
{
    normal Nf = faceforward(normalize(N), I);
    vector V = -normalize(I);
    color Cr = 0;
    if (texturename != "") {
        vector R = normalize(reflect(normalize(I), Nf));
        Cr = color environment(texturename, R);
    }
    Oi = Os;
    Ci = Os * Cs * (Ka * ambient() + Ks * specular(Nf, V, roughness) + Kr * Cr);
}
