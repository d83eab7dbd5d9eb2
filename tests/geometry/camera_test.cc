#include "renderer/camera.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

namespace pb {
namespace {

constexpr double kPi = 3.14159265358979323846;

double Rad(double degrees) { return degrees * kPi / 180; }

// Clip-space coordinates of p (x, y, z, w) under Projection() * View(), in double.
std::array<double, 4> ToClip(const Camera& camera, Vec3 p) {
  const Mat4 m = camera.Projection() * camera.View();
  std::array<double, 4> clip{};
  for (int r = 0; r < 4; ++r)
    clip[r] = double(m(r, 0)) * p.x + double(m(r, 1)) * p.y + double(m(r, 2)) * p.z + m(r, 3);
  return clip;
}

Vec3 Row(const Mat4& m, int r) { return {m(r, 0), m(r, 1), m(r, 2)}; }

void ExpectNear(Vec3 a, Vec3 b, float tol) {
  EXPECT_NEAR(a.x, b.x, tol);
  EXPECT_NEAR(a.y, b.y, tol);
  EXPECT_NEAR(a.z, b.z, tol);
}

// A view matrix must be a rotation (orthonormal, det +1) that takes the eye to the origin and
// puts the target straight ahead on -z.
void ExpectRigidLookAt(const Camera& camera) {
  const Mat4 view = camera.View();
  const Vec3 x = Row(view, 0), y = Row(view, 1), z = Row(view, 2);
  EXPECT_NEAR(Length(x), 1, 1e-5);
  EXPECT_NEAR(Length(y), 1, 1e-5);
  EXPECT_NEAR(Length(z), 1, 1e-5);
  EXPECT_NEAR(Dot(x, y), 0, 1e-5);
  EXPECT_NEAR(Dot(y, z), 0, 1e-5);
  EXPECT_NEAR(Dot(z, x), 0, 1e-5);
  EXPECT_NEAR(Dot(Cross(x, y), z), 1, 1e-5);  // right-handed
  EXPECT_EQ(view(3, 0), 0);
  EXPECT_EQ(view(3, 3), 1);
  ExpectNear(view.TransformPoint(camera.eye), {0, 0, 0}, 1e-5f);
  const float distance = Length(camera.target - camera.eye);
  ExpectNear(view.TransformPoint(camera.target), {0, 0, -distance}, 1e-5f);
}

TEST(OrbitCameraTest, EyeLiesOnTheSphereAroundTheOrigin) {
  for (float r : {1.f, 1.3f}) {
    for (float e : {0.f, 25.f, 89.f, 120.f, 150.f, -40.f}) {
      for (float a : {0.f, 45.f, -90.f, 200.f}) {
        const Camera camera = OrbitCamera(r, e, a);
        const Vec3 expected{float(r * std::cos(Rad(e)) * std::cos(Rad(a))),
                            float(r * std::sin(Rad(e))),
                            float(r * std::cos(Rad(e)) * std::sin(Rad(a)))};
        ExpectNear(camera.eye, expected, 1e-6f);
        EXPECT_NEAR(Length(camera.eye), r, 1e-6);
        ExpectNear(camera.target, {0, 0.25f, 0}, 0);
        EXPECT_EQ(camera.radius, r);
        EXPECT_EQ(camera.elevation_deg, e);
        EXPECT_EQ(camera.azimuth_deg, a);
        EXPECT_EQ(camera.fov_y_deg, 60.f);
      }
    }
  }
}

TEST(CameraTest, ViewIsARightHandedLookAt) {
  for (float e : {0.f, 30.f, 89.9f, 90.f, 90.1f, 135.f, -90.f}) {
    for (float a : {0.f, 33.f, 270.f}) {
      SCOPED_TRACE(testing::Message() << "elevation " << e << " azimuth " << a);
      ExpectRigidLookAt(OrbitCamera(1.5f, e, a));
    }
  }
  Camera custom;
  custom.eye = {0.3f, -2, 1};
  custom.target = {0.3f, 5, 1};  // looking straight up the requested up vector
  ExpectRigidLookAt(custom);
}

TEST(CameraTest, TargetProjectsToTheImageCentre) {
  for (const Camera& camera :
       {OrbitCamera(1.2f, 10, 20), OrbitCamera(1.5f, 140, -70), OrbitCamera(1.0f, 90, 45)}) {
    const auto clip = ToClip(camera, camera.target);
    EXPECT_GT(clip[3], 0);
    EXPECT_NEAR(clip[0] / clip[3], 0, 1e-5);
    EXPECT_NEAR(clip[1] / clip[3], 0, 1e-5);
  }
}

TEST(CameraTest, FrustumEdgesMapToTheImageBorder) {
  const Camera camera = OrbitCamera(1.4f, 25, 60);
  const Mat4 view = camera.View();
  const Vec3 right = Row(view, 0), up = Row(view, 1), forward = Row(view, 2) * -1.f;
  const float d = 0.8f, half = float(d * std::tan(Rad(30)));  // 60 degree vertical FOV
  const int size = 256;
  const auto pixel = [&](Vec3 p) {
    const auto clip = ToClip(camera, p);
    return Vec2{float((clip[0] / clip[3] + 1) / 2 * size),
                float((1 - clip[1] / clip[3]) / 2 * size)};
  };
  const Vec3 centre = camera.eye + forward * d;
  const Vec2 top = pixel(centre + up * half);
  EXPECT_NEAR(top.y, 0, 1e-3);  // row 0 is the top
  EXPECT_NEAR(top.x, size / 2, 1e-3);
  const Vec2 bottom = pixel(centre - up * half);
  EXPECT_NEAR(bottom.y, size, 1e-3);
  const Vec2 right_edge = pixel(centre + right * half);  // square aspect
  EXPECT_NEAR(right_edge.x, size, 1e-3);
  EXPECT_NEAR(right_edge.y, size / 2, 1e-3);
}

TEST(CameraTest, ProjectionMapsNearAndFarToTheDepthRange) {
  const Camera camera;
  const Mat4 proj = camera.Projection(0.1f, 50.f);
  const Vec3 near_point = proj.TransformPoint({0.02f, -0.01f, -0.1f});
  const Vec3 far_point = proj.TransformPoint({3.f, 2.f, -50.f});
  EXPECT_NEAR(near_point.z, -1, 1e-5);
  EXPECT_NEAR(far_point.z, 1, 1e-4);
}

TEST(OrbitCameraTest, OverTheTopMatchesTheMirroredAzimuth) {
  // Passing over the top at elevation 180 - e is the view from elevation e on the far side,
  // still upright because up stays (0, 1, 0).
  for (float e : {100.f, 120.f, 150.f}) {
    const Camera over = OrbitCamera(1.3f, e, 40);
    const Camera mirrored = OrbitCamera(1.3f, 180 - e, 220);
    ExpectNear(over.eye, mirrored.eye, 1e-5f);
    const Mat4 a = over.View(), b = mirrored.View();
    for (int i = 0; i < 16; ++i) EXPECT_NEAR(a.m[i], b.m[i], 1e-5) << i;
    EXPECT_GT(Row(a, 1).y, 0) << "image up must point to world +y";
  }
}

TEST(OrbitCameraTest, PoleViewIsTheLimitFromBelow) {
  for (float a : {0.f, 70.f, 180.f, 300.f}) {
    const Mat4 pole = OrbitCamera(1.5f, 90, a).View();
    const Mat4 below = OrbitCamera(1.5f, 89.99f, a).View();
    for (int i = 0; i < 16; ++i) EXPECT_NEAR(pole.m[i], below.m[i], 1e-3) << i;
    for (float v : pole.m) EXPECT_TRUE(std::isfinite(v));
  }
}

TEST(SampleCamerasTest, SameSeedSameViews) {
  const CameraSampling sampling;
  const std::vector<Camera> a = SampleCameras(sampling, 7, 16);
  const std::vector<Camera> b = SampleCameras(sampling, 7, 16);
  const std::vector<Camera> c = SampleCameras(sampling, 8, 16);
  ASSERT_EQ(a.size(), 16u);
  int differing = 0;
  for (int i = 0; i < 16; ++i) {
    EXPECT_EQ(a[i].eye.x, b[i].eye.x);
    EXPECT_EQ(a[i].eye.y, b[i].eye.y);
    EXPECT_EQ(a[i].eye.z, b[i].eye.z);
    differing += a[i].eye.x != c[i].eye.x;
  }
  EXPECT_EQ(differing, 16);
  // A prefix of a longer draw is the shorter draw.
  const std::vector<Camera> longer = SampleCameras(sampling, 7, 20);
  EXPECT_EQ(longer[15].eye.z, a[15].eye.z);
}

TEST(SampleCamerasTest, ParametersStayInRangeAndSpanIt) {
  CameraSampling sampling;
  sampling.radius_min = 1.1f;
  sampling.radius_max = 1.4f;
  sampling.elevation_min = 10;
  sampling.elevation_max = 150;
  sampling.azimuth_min = 0;
  sampling.azimuth_max = 90;
  sampling.azimuth_offset = -90;
  sampling.target = {0, 0.3f, 0.1f};
  sampling.fov_y_deg = 45;
  const std::vector<Camera> cameras = SampleCameras(sampling, 123, 2000);
  ASSERT_EQ(cameras.size(), 2000u);
  float lo_r = 10, hi_r = 0, lo_e = 1000, hi_e = -1000, lo_a = 1000, hi_a = -1000;
  for (const Camera& c : cameras) {
    lo_r = std::min(lo_r, c.radius), hi_r = std::max(hi_r, c.radius);
    lo_e = std::min(lo_e, c.elevation_deg), hi_e = std::max(hi_e, c.elevation_deg);
    lo_a = std::min(lo_a, c.azimuth_deg), hi_a = std::max(hi_a, c.azimuth_deg);
    const Camera expected = OrbitCamera(c.radius, c.elevation_deg, c.azimuth_deg, sampling.target);
    ExpectNear(c.eye, expected.eye, 1e-6f);
    ExpectNear(c.target, sampling.target, 0);
    EXPECT_EQ(c.fov_y_deg, 45.f);
  }
  EXPECT_GE(lo_r, 1.1f);
  EXPECT_LE(hi_r, 1.4f);
  EXPECT_GE(lo_e, 10.f);
  EXPECT_LE(hi_e, 150.f);
  EXPECT_GE(lo_a, -90.f);
  EXPECT_LE(hi_a, 0.f);
  // 2000 uniform draws reach within 1% of both ends.
  EXPECT_LT(lo_r, 1.103f);
  EXPECT_GT(hi_r, 1.397f);
  EXPECT_LT(lo_e, 11.4f);
  EXPECT_GT(hi_e, 148.6f);
  EXPECT_LT(lo_a, -89.1f);
  EXPECT_GT(hi_a, -0.9f);
}

TEST(SampleCamerasTest, NonPositiveCountIsEmpty) {
  EXPECT_TRUE(SampleCameras(CameraSampling{}, 1, 0).empty());
  EXPECT_TRUE(SampleCameras(CameraSampling{}, 1, -3).empty());
}

TEST(TurntableCamerasTest, EvenlySpacedAzimuthsAtOneElevation) {
  const std::vector<Camera> cameras = TurntableCameras(6, 20, 1.5f);
  ASSERT_EQ(cameras.size(), 6u);
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(cameras[i].azimuth_deg, 60.0 * i, 1e-4);
    EXPECT_EQ(cameras[i].elevation_deg, 20.f);
    EXPECT_NEAR(Length(cameras[i].eye), 1.5, 1e-5);
    EXPECT_NEAR(cameras[i].eye.y, 1.5 * std::sin(Rad(20)), 1e-5);
    ExpectNear(cameras[i].target, {0, 0.25f, 0}, 0);
    // Consecutive eyes are 60 degrees apart around the y axis.
    const Camera& next = cameras[(i + 1) % 6];
    const Vec3 a{cameras[i].eye.x, 0, cameras[i].eye.z}, b{next.eye.x, 0, next.eye.z};
    EXPECT_NEAR(Dot(Normalize(a), Normalize(b)), 0.5, 1e-5);
    EXPECT_NEAR(Cross(a, b).y, -Length(Cross(a, b)), 1e-5);  // always the same way round
  }
  EXPECT_TRUE(TurntableCameras(0).empty());
}

}  // namespace
}  // namespace pb
