<?xml version="1.0"?>
<!-- Lets Drake's parser resolve package://smartgait_models/<robot>/<file>. -->
<package format="2">
  <name>smartgait_models</name>
  <version>0.1.0</version>
  <description>Robot models and offline gait libraries for smartgait.</description>
  <maintainer email="maintainers@smartgait.invalid">smartgait</maintainer>
  <license>BSD-3-Clause</license>
</package>
