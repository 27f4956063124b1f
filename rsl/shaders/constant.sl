/* constant: the surface's own colour (RISpec 3.2 appendix A). */
surface constant()
{
    Oi = Os;
    Ci = Os * Cs;
}
