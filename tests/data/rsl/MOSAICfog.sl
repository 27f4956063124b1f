/* MOSAICfog (for the lucille scene, written here): Blender's mist between
 * Sta and Di along the view ray when isMist is on (off in the scene). */
volume MOSAICfog(float Sta = 0; float Di = 0; float Hi = 0; float Misi = 0; float isMist = 0;
                 float MistType = 0; color MistCol = 0;)
{
    if (isMist > 0 && Sta < Di) {
        float along = clamp((length(I) - Sta) / (Di - Sta), 0, 1);
        if (MistType == 0) along = along * along;
        else if (MistType == 2) along = sqrt(along);
        float keep = mix(1 - along, 0, Misi);
        Ci = mix(MistCol, Ci, keep);
        Oi = mix(color (1, 1, 1), Oi, keep);
    }
}
