// FB1 prediction (slamcore/reference/predict.py; the same computation as plugins/opencl/kernels/predict.cl) of one
// particle from its pose p0. Per reading r the mode's main gives U(3r..) (the reading), SD(2r..) (noise std),
// D0(2r..) (noise-free displacement) and JAC(4r..) (its Jacobian in the readings, row-major).

void displacement(float u0, float u1, float dt, out float ds, out float dth) {
    u0 *= SCALE0; u1 *= SCALE1;
#if MOTION == 1
    ds = 0.5 * (u0 + u1); dth = (u1 - u0) / TRACK_WIDTH;
#elif MOTION == 2
    ds = u0 * dt; dth = u1 * dt;
#else
    float t = tan(u1);
    float vc = u0 / (1.0 - t * ENC_OFFSET / WHEELBASE);
    ds = vc * dt; dth = vc * dt * t / WHEELBASE;
#endif
}

void predict_particle(int m, vec3 p0, int n, uint step, uint k0, uint k1, out vec3 ps, out vec3 pred,
                      out float C[9]) {
    float x0 = p0.x, y0 = p0.y, t0 = p0.z;
    if (n == 0) {
        ps = p0; pred = p0;
        for (int i = 0; i < 9; ++i) C[i] = 0.0;
        return;
    }
    float x = x0, y = y0, acc = 0.0;
    vec4 z = vec4(0.0);
    for (int r = 0; r < n; ++r) {
        if ((r & 1) == 0) z = normals(uint(m), uint(r >> 1), 1u, step, k0, k1);
        float e0 = (r & 1) == 1 ? z.z : z.x, e1 = (r & 1) == 1 ? z.w : z.y;
        float ds, dth;
        displacement(U(3 * r) + SD(2 * r) * e0, U(3 * r + 1) + SD(2 * r + 1) * e1, U(3 * r + 2), ds, dth);
        float a = t0 + acc + 0.5 * dth;
        x += ds * cos(a); y += ds * sin(a);
        acc += dth;
    }
    ps = vec3(x, y, wrap(t0 + acc));
    float sx = 0.0, sy = 0.0;
    acc = 0.0;
    for (int r = 0; r < n; ++r) {
        float a = t0 + acc + 0.5 * D0(2 * r + 1);
        sx += D0(2 * r) * cos(a); sy += D0(2 * r) * sin(a);
        acc += D0(2 * r + 1);
    }
    pred = vec3(x0 + sx, y0 + sy, wrap(t0 + acc));
    float R00 = 0.0, R01 = 0.0, R02 = 0.0, R11 = 0.0, R12 = 0.0, R22 = 0.0, px = 0.0, py = 0.0;
    acc = 0.0;
    for (int r = 0; r < n; ++r) {
        float ds = D0(2 * r), dth = D0(2 * r + 1);
        float a = t0 + acc + 0.5 * dth, c = cos(a), s = sin(a);
        acc += dth;
        px += ds * c; py += ds * s;
        float A = -(sy - py), B = sx - px, h = 0.5 * ds;
        float j00 = JAC(4 * r), j01 = JAC(4 * r + 1), j10 = JAC(4 * r + 2), j11 = JAC(4 * r + 3);
        float w00 = c * j00 - h * s * j10 + A * j10, w01 = c * j01 - h * s * j11 + A * j11;
        float w10 = s * j00 + h * c * j10 + B * j10, w11 = s * j01 + h * c * j11 + B * j11;
        float v0 = SD(2 * r) * SD(2 * r), v1 = SD(2 * r + 1) * SD(2 * r + 1);
        R00 += w00 * w00 * v0 + w01 * w01 * v1;
        R11 += w10 * w10 * v0 + w11 * w11 * v1;
        R22 += j10 * j10 * v0 + j11 * j11 * v1;
        R01 += w00 * w10 * v0 + w01 * w11 * v1;
        R02 += w00 * j10 * v0 + w01 * j11 * v1;
        R12 += w10 * j10 * v0 + w11 * j11 * v1;
    }
    C[0] = R00; C[1] = R01; C[2] = R02;
    C[3] = R01; C[4] = R11; C[5] = R12;
    C[6] = R02; C[7] = R12; C[8] = R22;
}
