// SPDX-License-Identifier: Apache-2.0
//
// The simulated camera: pinhole intrinsics and a 6-DOF pose in the world.
//
// World frame: x to the right, y forward (horizontal), z up; the water
// surface is the plane z = 0 and everything under water has z < 0. Camera
// frame (OpenCV): x right, y down, z along the optical axis.

#ifndef DIVERLINK_SIM_CAMERA_H_
#define DIVERLINK_SIM_CAMERA_H_

#include <Eigen/Geometry>
#include <optional>

#include "opencv2/core.hpp"

namespace diverlink::sim {

struct Intrinsics {
  int width = 640;
  int height = 480;
  float fx = 500.0f;
  float fy = 500.0f;
  float cx = 320.0f;
  float cy = 240.0f;

  // Square pixels, principal point at the centre, `horizontal_fov_deg`
  // across the width.
  static Intrinsics FromFov(int width, int height, float horizontal_fov_deg);
};

struct CameraPose {
  Eigen::Vector3f position = Eigen::Vector3f(0, 0, -1.5f);
  // world_from_camera rotation. Default: looking along +y, level.
  Eigen::Matrix3f rotation = LookRotation(0.0f, 0.0f, 0.0f);

  // The rotation of a camera that looks in direction (yaw about +z from the
  // +y axis, positive to the left; pitch up from horizontal; roll about the
  // optical axis), all in radians.
  static Eigen::Matrix3f LookRotation(float yaw, float pitch, float roll);

  bool operator==(const CameraPose& other) const {
    return position == other.position && rotation == other.rotation;
  }
};

// Projects a world point; nullopt when it is behind the camera (z < 1 cm).
// `depth` receives the point's distance along the optical axis.
std::optional<cv::Point2f> Project(const Intrinsics& k, const CameraPose& pose,
                                   const Eigen::Vector3f& world,
                                   float* depth = nullptr);

}  // namespace diverlink::sim

#endif  // DIVERLINK_SIM_CAMERA_H_
