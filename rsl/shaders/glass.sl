/* glass: a thin transparent surface without rays (spangle's): a reflection
 * weighted by Schlick's fresnel and a highlight; the rest passes through. */
surface glass(float Ka = .2; float Ks = .5; float Kr = 1; float Kt = 1;
              float roughness = .05; float eta = 1.5; string envname = "";)
{
    normal Nf = faceforward(normalize(N), I);
    vector V = -normalize(I);
    float r0 = (eta - 1) / (eta + 1);
    r0 *= r0;
    float c = clamp(Nf . V, 0, 1), m = 1 - c;
    float fr = r0 + (1 - r0) * m * m * m * m * m;
    color e = 0;
    if (envname != "") {
        vector R = normalize(reflect(normalize(I), Nf));
        e = color environment(envname, R);
    }
    float kt = clamp(Kt, 0, 1);
    Oi = Os * (fr + (1 - kt) * (1 - fr));
    Ci = Os * (Cs * Ka * ambient() * (1 - kt) + Ks * specular(Nf, V, roughness) + Kr * fr * e);
}
