/* MOSAICsurface (for the lucille scene, written here from what Blender's
 * material controls mean): the diffuse colour DifCol (or a ColMap texture)
 * lit by ambient, diffuse (Ref) and a highlight (Spec, hardness Hard), Emit
 * added, Alpha its opacity. Blender's ray-traced mirror, occlusion and
 * subsurface controls are accepted and left alone. */
surface MOSAICsurface(float Amb = 0.5; float Ref = 0.8; float Spec = 0.5; float Hard = 12.5;
                      float Alpha = 1; float Emit = 0; float ColMix = 1; color DifCol = 0.8;
                      color SpecCol = 1; color AmbCol = 0; string ColMap = "";
                      float ColOfSz[4] = {0, 0, 1, 1};
                      float RayMir = 1; float Tralu = 0; float IOR = 1.5; float isRayMirror = 0;
                      float isRayTransp = 0; float isShadeless = 0; float isOcclusion = 0;
                      float SetIndex = 0; float SetMode = 1; varying float Ms = -1;)
{
    if (SetMode == 0 || Ms == -1 || SetIndex == Ms) {
        normal Nf = normalize(faceforward(N, I));
        vector V = -normalize(I);
        color base = Cs * DifCol;
        if (ColMap != "") {
            float ss = s * ColOfSz[2] - (ColOfSz[2] - 1) / 2 + ColOfSz[0];
            float tt = t * ColOfSz[3] - (ColOfSz[3] - 1) / 2 - ColOfSz[1];
            base = mix(DifCol, color texture(ColMap, ss, tt), ColMix);
        }
        Ci = base;
        if (isShadeless == 0) {
            color light = Emit + (ambient() + AmbCol) * Amb + Ref * diffuse(Nf);
            if (Tralu > 0) light += Tralu * diffuse(-Nf);
            Ci = base * light + SpecCol * Spec * specular(Nf, V, PI / Hard);
        }
        Oi = Os * Alpha;
        Ci *= Oi;
    } else if (SetMode != 2) {
        Ci = 0;
        Oi = 0;
    }
}
