/* dented: worn dents, a 1/f sum of |0.5 - noise| over maxoctaves octaves of
 * the shader-space point, raised to power, pushing P in along N (spangle's
 * version, written from what the C++ standard library computes). */
displacement dented(float Km = 1; float power = 3; float frequency = 1; float maxoctaves = 6;)
{
    point p = transform("shader", P) * frequency;
    float magnitude = 0, size = 1, i;
    for (i = 0; i < maxoctaves; i += 1) {
        magnitude += abs(0.5 - float noise(p * size)) / size;
        size *= 2;
    }
    P -= normalize(N) * Km * pow(magnitude, power);
    N = calculatenormal(P);
}
