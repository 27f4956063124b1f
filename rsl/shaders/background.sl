/* background: the image over a colour; alpha becomes 1. */
imager background(color background = 1;)
{
    Ci += background * (1 - alpha);
    alpha = 1;
}
