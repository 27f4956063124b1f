/* myval (for Aqsis's aov example, written here from what the scene asks):
 * matte, and an output variable `myval` holding a random number per point. */
surface myval(float Ka = 1; float Kd = 1; output varying float myval = 0;)
{
    myval = random();
    normal Nf = faceforward(normalize(N), I);
    Oi = Os;
    Ci = Os * Cs * (Ka * ambient() + Kd * diffuse(Nf));
}
