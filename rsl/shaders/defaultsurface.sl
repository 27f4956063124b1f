/* defaultsurface: a headlight, Ka + Kd (I.N)^2 (RISpec 3.2 appendix A). */
surface defaultsurface(float Ka = .2; float Kd = .8;)
{
    normal Nf = faceforward(normalize(N), I);
    vector V = -normalize(I);
    float d = Nf . V;
    Oi = Os;
    Ci = Os * Cs * (Ka + Kd * d * d);
}
