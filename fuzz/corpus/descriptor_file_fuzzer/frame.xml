<?xml version="1.0"?>
<opencv_storage>
<sensor>sonar</sensor>
<frames>
  <_>
    <timestamp>12.5</timestamp>
    <descriptors type_id="opencv-matrix">
      <rows>2</rows>
      <cols>4</cols>
      <dt>u</dt>
      <data>1 2 3 4 5 6 7 8</data></descriptors></_></frames>
</opencv_storage>
