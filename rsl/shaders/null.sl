/* null: black, opaque as Os (depth, matte and shadow passes). */
surface null()
{
    Oi = Os;
    Ci = 0;
}
