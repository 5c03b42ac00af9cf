// SPDX-License-Identifier: Apache-2.0

#include "sim/camera.h"

#include <cmath>

namespace diverlink::sim {

Intrinsics Intrinsics::FromFov(int width, int height,
                               float horizontal_fov_deg) {
  Intrinsics k;
  k.width = width;
  k.height = height;
  const float half =
      horizontal_fov_deg * 0.5f * static_cast<float>(M_PI) / 180.0f;
  k.fx = k.fy = 0.5f * static_cast<float>(width) / std::tan(half);
  k.cx = 0.5f * static_cast<float>(width);
  k.cy = 0.5f * static_cast<float>(height);
  return k;
}

Eigen::Matrix3f CameraPose::LookRotation(float yaw, float pitch, float roll) {
  // A level camera looking along +y: camera x = world x, camera y (down) =
  // world -z, camera z (forward) = world y.
  Eigen::Matrix3f level;
  level.col(0) = Eigen::Vector3f(1, 0, 0);
  level.col(1) = Eigen::Vector3f(0, 0, -1);
  level.col(2) = Eigen::Vector3f(0, 1, 0);
  const Eigen::Matrix3f r = (Eigen::AngleAxisf(yaw, Eigen::Vector3f::UnitZ()) *
                             Eigen::AngleAxisf(pitch, Eigen::Vector3f::UnitX()))
                                .toRotationMatrix();
  return r * level *
         Eigen::AngleAxisf(roll, Eigen::Vector3f::UnitZ()).toRotationMatrix();
}

std::optional<cv::Point2f> Project(const Intrinsics& k, const CameraPose& pose,
                                   const Eigen::Vector3f& world, float* depth) {
  const Eigen::Vector3f c = pose.rotation.transpose() * (world - pose.position);
  if (depth) *depth = c.z();
  if (c.z() < 0.01f) return std::nullopt;
  return cv::Point2f(k.fx * c.x() / c.z() + k.cx, k.fy * c.y() / c.z() + k.cy);
}

}  // namespace diverlink::sim
