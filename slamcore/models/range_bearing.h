// The range-bearing sensor's branch of slamcore/device/measure.h (slamcore.models.range_bearing.RangeBearing
// .device_source): point landmarks, with the constants of RangeBearing.device_constants.
// the prediction of landmark (lx, ly) from pose (x, y, th) with the sensor at offset (OX, OY, YAW)
// (slamcore.models.range_bearing.RangeBearing.terms)
FN Jacobians meas_jacobians(float x, float y, float th, Landmark l) {
    Jacobians o;
    float c = cos(th), s = sin(th);
    float dpx = -OX * s - OY * c, dpy = OX * c - OY * s;
    float dx = l.mu[0] - (x + OX * c - OY * s), dy = l.mu[1] - (y + OX * s + OY * c);
    float q = max(dx * dx + dy * dy, 1e-18f), r = sqrt(q);
    o.Hm[0] = dx / r; o.Hm[1] = dy / r; o.Hm[2] = -dy / q; o.Hm[3] = dx / q;
    o.z = MAKE2(r, wrap(ATAN2(dy, dx) - th - YAW));
    o.Hs[0] = -o.Hm[0]; o.Hs[1] = -o.Hm[1]; o.Hs[2] = -(o.Hm[0] * dpx + o.Hm[1] * dpy);
    o.Hs[3] = -o.Hm[2]; o.Hs[4] = -o.Hm[3]; o.Hs[5] = -(o.Hm[2] * dpx + o.Hm[3] * dpy) - 1.0f;
    return o;
}

FN V2 meas_innovation(float z0, float z1, V2 zh) { return MAKE2(z0 - zh.x, wrap(z1 - zh.y)); }

// whether the landmark lies in the sensor's range and field of view from pose (x, y, th)
FN bool meas_sees(float x, float y, float th, Landmark l) {
    float c = cos(th), s = sin(th);
    float dx = l.mu[0] - (x + OX * c - OY * s), dy = l.mu[1] - (y + OX * s + OY * c);
    float q = dx * dx + dy * dy;
    bool ok = q <= MAX_RANGE2 && q >= MIN_RANGE2;
#if LIMITED_FOV
    ok = ok && (dx * cos(th + YAW) + dy * sin(th + YAW) >= COS_HALF_FOV * sqrt(q));
#endif
    return ok;
}

// the inverse observation at the pose, covariance G Q G^T with G = [[c, -r s], [s, r c]]
FN Landmark meas_initialize(float x, float y, float th, float r, float b) {
    Landmark l;
    float c0 = cos(th), s0 = sin(th), phi = th + YAW + b;
    float c = cos(phi), s = sin(phi);
    l.mu[0] = x + OX * c0 - OY * s0 + r * c;
    l.mu[1] = y + OX * s0 + OY * c0 + r * s;
    l.C[0] = c * c * Q0 + r * r * s * s * Q1;
    l.C[1] = c * s * Q0 - r * r * s * c * Q1;
    l.C[2] = l.C[1];
    l.C[3] = s * s * Q0 + r * r * c * c * Q1;
    l.a[0] = 0.0f;
    return l;
}
