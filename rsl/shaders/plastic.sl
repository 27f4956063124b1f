/* plastic: diffuse in the surface's colour, a highlight in specularcolor
 * (RISpec 3.2 appendix A; specular() with PRMan's exponent 8/roughness). */
surface plastic(float Ks = .5; float Kd = .5; float Ka = 1; float roughness = .1;
                color specularcolor = 1;)
{
    normal Nf = faceforward(normalize(N), I);
    vector V = -normalize(I);
    Oi = Os;
    Ci = Os * (Cs * (Ka * ambient() + Kd * diffuse(Nf)) + specularcolor * Ks * specular(Nf, V, roughness));
}
