/* wood2: solid wood in shader space scaled by txtscale: rings around z
 * perturbed by noise, a fine grain, lit like plastic (spangle's version of
 * the BMRT example, written from what the C++ standard library computes). */
surface wood2(float Ka = 1; float Kd = .75; float Ks = .4; float roughness = .1;
              color specularcolor = 1; float ringscale = 15; float txtscale = 1;
              color lightwood = color (.69, .44, .25); color darkwood = color (.35, .22, .08);
              float grainy = 1;)
{
    point PP = transform("shader", P) * txtscale;
    float x = xcomp(PP), y = ycomp(PP), z = zcomp(PP);
    float my_t = z / ringscale + float noise(point (x * 8, y * 8, z)) / 16;
    float r = ringscale * float noise(point (x, my_t, y + 12.93));
    r -= floor(r);
    r = 0.2 + 0.8 * smoothstep(0.2, 0.55, r) * (1 - smoothstep(0.75, 0.8, r));
    float r2 = grainy * (1.3 - float noise(point (x * 128 + 5, z * 8 - 3, y * 128 + 1))) + (1 - grainy);
    float k = r * r2 * r2;
    color Ct = lightwood * (1 - k) + darkwood * k;
    normal Nf = faceforward(normalize(N), I);
    vector V = -normalize(I);
    Oi = Os;
    Ci = Os * (Ct * (Ka * ambient() + Kd * diffuse(Nf)) + specularcolor * Ks * specular(Nf, V, roughness));
}
