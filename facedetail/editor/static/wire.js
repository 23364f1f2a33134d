// The editor's binary messages (facedetail/editor/wire.py): "FDE1", uint32 LE header length,
// the JSON header, padding to 8, then the arrays, each viewed in place (no copy).
const TYPES = { f8: Float64Array, f4: Float32Array, f2: Uint16Array, u4: Uint32Array,
                u2: Uint16Array, u1: Uint8Array };

export function decode(buffer) {
  const dv = new DataView(buffer);
  const magic = String.fromCharCode(dv.getUint8(0), dv.getUint8(1), dv.getUint8(2), dv.getUint8(3));
  if (magic !== "FDE1") throw new Error("not an editor message");
  const n = dv.getUint32(4, true);
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, 8, n)));
  const start = 8 + n + ((8 - ((8 + n) % 8)) % 8);
  const arrays = {};
  for (const e of header.arrays) {
    const T = TYPES[e.dtype];
    arrays[e.name] = { data: new T(buffer, start + e.offset, e.nbytes / T.BYTES_PER_ELEMENT),
                       shape: e.shape, dtype: e.dtype };
  }
  delete header.arrays;
  return { header, arrays };
}
